"""The one owner of the time loop (DESIGN §3, §4).

``rollout`` takes params built once, the initial state and inputs drawn before the loop (broadcast schedule,
loss masks, positioning noise), and fills a preallocated record. Everything it calls is a pure step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import Estimator, StepInputs
from uuvgrukf.kernels.controller import control_step
from uuvgrukf.kernels.current import disturbance
from uuvgrukf.kernels.formation import follower_desired
from uuvgrukf.kernels.hydro import linearising_tau
from uuvgrukf.kernels.plant import advance
from uuvgrukf.sim.params import SimParams


class NonFiniteStateError(UserError):
    """The simulation produced NaN or inf (diverging gains, a broken estimate)."""


@dataclass(frozen=True)
class RolloutInputs:
    broadcast: np.ndarray  # (T,) bool: broadcast instants
    received: np.ndarray  # (B, T, F) bool: that broadcast reached follower f
    noise: np.ndarray | None = None  # (B, M, F, 10) positioning noise added to each broadcast, or None


@dataclass(frozen=True)
class Record:
    """Everything recorded per step; vehicle 0 is the leader. Desired states are built from the TRUE leader."""

    t: np.ndarray  # (T,)
    eta: np.ndarray  # (B, T, N, 5)
    eta_dot: np.ndarray  # (B, T, N, 5)
    eta_d: np.ndarray  # (B, T, N, 5) leader: its plan; followers: Eq. 30 on the true leader
    eta_dot_d: np.ndarray  # (B, T, N, 5)
    hat: np.ndarray  # (B, T, F, 10) the leader estimate each follower used
    u_lin: np.ndarray  # (B, T, N, 5) linearised control input
    tau: np.ndarray  # (B, T, N, 5) applied body forces and moments [N, N m] (plant=hydro; NaN under plant=fl)
    saturated: np.ndarray  # (B, T, N) bool: an actuator limit cut tau in that control period
    broadcast: np.ndarray  # (T,)
    received: np.ndarray  # (B, T, F)
    yaw_cmd: np.ndarray  # (B, T) the leader plan's commanded (unsmoothed) yaw rate
    dive_cmd: np.ndarray  # (B, T) and dive rate
    # per-step estimator outputs by name, (B, T, F), NaN in rows without them (the IMM's mode probabilities)
    extras: dict[str, np.ndarray] = field(default_factory=dict)


def record_bytes(batch: int, steps: int, vehicles: int) -> int:
    """Bytes of the :class:`Record` of one rollout: six ``(B, T, N, 5)`` and one ``(B, T, F, 10)`` float64
    arrays, the ``(B, T, F)`` received and ``(B, T, N)`` saturated masks, the two ``(B, T)`` commands, and the
    plan grid (at most one ``(T, 17)`` block per row)."""
    F = vehicles - 1
    return batch * steps * (6 * vehicles * 5 * 8 + F * 10 * 8 + F + vehicles + 2 * 8 + 17 * 8)


def rollout(
    params: SimParams,
    estimator: Estimator,
    eta0: np.ndarray,
    eta_dot0: np.ndarray,
    inputs: RolloutInputs,
    progress: Callable[[int], None] | None = None,
    row_names: Sequence[str] | None = None,
) -> Record:
    """Simulate the formation for ``params.n_steps`` control periods (t = k dt, k = 0 .. T-1)."""
    B, N, T, dt = params.batch, params.n_vehicles, params.n_steps, params.dt
    F = N - 1
    assert eta0.shape == (B, N, 5) and eta_dot0.shape == (B, N, 5), (eta0.shape, (B, N, 5))
    assert inputs.broadcast.shape == (T,) and inputs.received.shape == (B, T, F)
    broadcast_index = np.cumsum(inputs.broadcast) - 1  # packet number m at broadcast steps

    rec = {name: np.empty((B, T, N, 5)) for name in ("eta", "eta_dot", "eta_d", "eta_dot_d", "u_lin", "tau")}
    rec["saturated"] = np.empty((B, T, N), dtype=bool)
    hat = np.empty((B, T, F, 10))
    eta, eta_dot = eta0.copy(), eta_dot0.copy()
    W_hat = np.full((B, N, 5, params.controller.centres.shape[0]), params.controller.w0)
    leader0 = np.concatenate([eta[:, 0], eta_dot[:, 0]], -1)
    est_state = estimator.init(leader0, F)
    extra_names = tuple(getattr(estimator, "extra_names", ()))
    extra = np.full((B, T, F, len(extra_names)), np.nan) if extra_names else None
    no_packet = np.zeros((B, F, 10))
    silent = np.zeros((B, F), dtype=bool)
    offsets = params.offsets
    d_known = None
    hydro = params.plant.hydro
    current = params.plant.current if hydro is None else hydro.current
    # the rate limit's previous thrust at t = 0: the trim that holds the initial state (u_lin = 0)
    tau = np.zeros((B, N, 5)) if hydro is None else linearising_tau(hydro.nominal, eta, eta_dot, np.zeros((B, N, 5)))
    report_every = max(1, T // 100)
    plan, rows = (params.plan.eta, params.plan.eta_dot, params.plan.eta_ddot), params.plan_rows

    for k in range(T):
        t = k * dt
        plan_eta, plan_dot, plan_ddot = (a[rows, k] for a in plan)
        leader = np.concatenate([eta[:, 0], eta_dot[:, 0]], -1)
        is_bc = bool(inputs.broadcast[k])
        if is_bc:
            packet = np.broadcast_to(leader[:, None, :], (B, F, 10))
            if inputs.noise is not None:
                packet = packet + inputs.noise[:, broadcast_index[k]]
            step_in = StepInputs(k, leader, True, inputs.received[:, k], packet)
        else:
            step_in = StepInputs(k, leader, False, silent, no_packet)
        est_state, X_hat = estimator.step(est_state, step_in)
        if extra is not None:
            extra[:, k] = estimator.extras(est_state)

        # desired states for control: the leader's plan, followers from their estimate (Eq. 30-31, A7)
        des_eta = np.empty((B, N, 5))
        des_dot = np.empty((B, N, 5))
        des_ddot = np.empty((B, N, 5))
        des_eta[:, 0], des_dot[:, 0], des_ddot[:, 0] = plan_eta, plan_dot, plan_ddot
        if F:  # one call: [estimate used for control, true leader for the record]
            both = np.stack([X_hat, np.broadcast_to(leader[:, None], X_hat.shape)], 1)  # (B, 2, F, 10)
            d_eta, d_dot, d_ddot = follower_desired(both, offsets, plan_ddot[:, None, None])
            des_eta[:, 1:], des_dot[:, 1:], des_ddot[:, 1:] = d_eta[:, 0], d_dot[:, 0], d_ddot[:, 0]
            rec["eta_d"][:, k, 1:], rec["eta_dot_d"][:, k, 1:] = d_eta[:, 1], d_dot[:, 1]
        rec["eta_d"][:, k, 0], rec["eta_dot_d"][:, k, 0] = plan_eta, plan_dot

        if params.compensate_current and current is not None:
            d_known = disturbance(current, eta, t)
        u_lin, W_hat = control_step(params.controller, W_hat, eta, eta_dot, des_eta, des_dot, des_ddot, d_known)

        rec["eta"][:, k], rec["eta_dot"][:, k], rec["u_lin"][:, k] = eta, eta_dot, u_lin
        hat[:, k] = X_hat
        if not (np.isfinite(u_lin).all() and np.isfinite(X_hat).all()):
            _raise_non_finite(u_lin, X_hat, t, row_names)
        eta, eta_dot, tau, rec["saturated"][:, k] = advance(params.plant, eta, eta_dot, u_lin, tau, t, dt,
                                                             step=k + 1 < T)
        rec["tau"][:, k] = tau
        if progress is not None and (k % report_every == 0 or k == T - 1):
            progress(k + 1)

    return Record(
        t=np.arange(T) * dt, hat=hat, broadcast=inputs.broadcast.copy(), received=inputs.received.copy(),
        yaw_cmd=params.plan.yaw_cmd[rows], dive_cmd=params.plan.dive_cmd[rows],
        extras={} if extra is None else {n: extra[..., i] for i, n in enumerate(extra_names)}, **rec
    )


def _raise_non_finite(u_lin: np.ndarray, X_hat: np.ndarray, t: float, row_names: Sequence[str] | None) -> None:
    bad_u = ~np.isfinite(u_lin).all(-1)  # (B, N)
    if bad_u.any():
        b, i = map(int, np.argwhere(bad_u)[0])
        what = f"vehicle {i} ({'leader' if i == 0 else f'follower UUV{i + 1}'})"
    else:
        b, f = map(int, np.argwhere(~np.isfinite(X_hat).all(-1))[0])
        what = f"the leader estimate of follower UUV{f + 2}"
    row = row_names[b] if row_names is not None else f"row {b}"
    raise NonFiniteStateError(f"non-finite state in {row}, {what}, at t = {t:.2f} s (unstable gains or inputs?)")

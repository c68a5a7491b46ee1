"""The one owner of the time loop (DESIGN §3, §4).

``rollout`` takes params built once, the initial state and inputs drawn before the loop (broadcast schedule,
loss masks, positioning noise), and fills a preallocated record of the rows it is asked to save, and the streaming
metrics of every row. Two loops with one meaning: the numpy loop below (the readable reference; everything it
calls is a pure step) and the compiled one of :mod:`uuvgrukf.sim.kernels_nb` (``backend="numba"``), equal to it
within rounding (tests/test_backends.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from uuvgrukf.analysis.stream import StreamSpec, after_mask, finalise, follower_errors
from uuvgrukf.analysis.stream import new as new_accumulators
from uuvgrukf.analysis.stream import update as update_accumulators
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import Estimator
from uuvgrukf.kernels.controller import control_step
from uuvgrukf.kernels.current import at_vehicles, disturbance
from uuvgrukf.kernels.formation import follower_desired
from uuvgrukf.kernels.hydro import linearising_tau
from uuvgrukf.kernels.plant import advance
from uuvgrukf.sim.delivery import Fusion, arrival_steps
from uuvgrukf.sim.link import Link
from uuvgrukf.sim.medium import Medium, decide_frame
from uuvgrukf.sim.params import SimParams


class NonFiniteStateError(UserError):
    """The simulation produced NaN or inf (diverging gains, a broken estimate)."""


@dataclass(frozen=True)
class RolloutInputs:
    broadcast: np.ndarray  # (T,) bool: broadcast instants
    received: np.ndarray  # (B, T, F) bool: that broadcast reached follower f (with ``link``: the burst layer's)
    noise: np.ndarray | None = None  # (B, M, F, 10) positioning noise added to each broadcast, or None
    link: Link | None = None  # channel=acoustic: reception also decided in the loop (uuvgrukf.sim.link)
    delay_s: float = 0.0  # the other kinds: a fixed stamp-to-decode delay (acoustic: the link's own)
    medium: Medium | None = None  # channel.mac=aloha|tdma: every vehicle transmits (uuvgrukf.sim.medium)
    compensate: bool = True  # fuse a delayed packet at its stamp (kalman.delay_compensation, sim.delivery)

    def replace(self, **kw) -> RolloutInputs:
        return dataclasses.replace(self, **kw)


@dataclass(frozen=True)
class Record:
    """What one rollout returns; vehicle 0 is the leader. Desired states are built from the TRUE leader.

    The per-step arrays hold the saved rows only (``rows``; by default every row); ``metrics`` holds the
    streaming metrics of every row (:func:`uuvgrukf.analysis.stream.finalise`) when a ``stream`` was given."""

    t: np.ndarray  # (T,)
    eta: np.ndarray  # (R, T, N, 5)
    eta_dot: np.ndarray  # (R, T, N, 5)
    eta_d: np.ndarray  # (R, T, N, 5) leader: its plan; followers: Eq. 30 on the true leader
    eta_dot_d: np.ndarray  # (R, T, N, 5)
    hat: np.ndarray  # (R, T, F, 10) the leader estimate each follower used
    u_lin: np.ndarray  # (R, T, N, 5) linearised control input
    tau: np.ndarray  # (R, T, N, 5) applied body forces and moments [N, N m] (plant=hydro; NaN under plant=fl)
    saturated: np.ndarray  # (R, T, N) bool: an actuator limit cut tau in that control period
    broadcast: np.ndarray  # (T,)
    received: np.ndarray  # (R, T, F)
    yaw_cmd: np.ndarray  # (R, T) the leader plan's commanded (unsmoothed) yaw rate
    dive_cmd: np.ndarray  # (R, T) and dive rate
    # per-step estimator outputs by name, (R, T, F), NaN in rows without them (the IMM's mode probabilities)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    rows: np.ndarray | None = None  # (R,) the batch rows saved (None: all, in order)
    metrics: dict[str, np.ndarray] | None = None  # streaming metrics of every row
    # channel=acoustic, every row, per broadcast and follower (B, P, F): "received" (the loop's decisions),
    # "range_m" (at transmit time), "snr_db" (the packet's, faded)
    link: dict[str, np.ndarray] | None = None
    # channel.mac=aloha|tdma: "pair_cause" (B, P, N, N) [sender, receiver] of every packet (sim.medium.CAUSES),
    # "heard_age_s" (B, P, N, N), "believed_sep_m" and "true_sep_m" (B, P, F) (sim.medium.believed_separation)
    medium: dict[str, np.ndarray] | None = None
    # every row, per broadcast and follower (B, P, F): "delay_s" (stamp to decode), "arrival" (the control step it
    # is used from, sim.delivery; beyond the run: never), "received", "fused" (received, arrived within the run and
    # not dropped); with a medium, "cause" (of the direct packet, sim.medium.CAUSES) and "relayed"
    packets: dict[str, np.ndarray] | None = None
    backend: str = "numpy"
    compile_s: float = 0.0  # numba: the first call's compile or cache-load time
    # (R, T, N, 3) the current V_c^n each vehicle felt at t_k, at its own depth (north, east, down [m/s]); zero
    # without a current (uuvgrukf.kernels.current.at_vehicles)
    current: np.ndarray | None = None


BACKENDS = ("numba", "numpy")


def record_bytes(batch: int, steps: int, vehicles: int) -> int:
    """Bytes of the :class:`Record` of ``batch`` saved rows: six ``(R, T, N, 5)``, one ``(R, T, N, 3)`` (the
    current) and one ``(R, T, F, 10)`` float64 arrays, the ``(R, T, F)`` received and ``(R, T, N)`` saturated
    masks, the two ``(R, T)`` commands, and the plan grid (at most one ``(T, 17)`` block per row)."""
    F = vehicles - 1
    return batch * steps * (6 * vehicles * 5 * 8 + vehicles * 3 * 8 + F * 10 * 8 + F + vehicles + 2 * 8 + 17 * 8)


def rollout(
    params: SimParams,
    estimator: Estimator,
    eta0: np.ndarray,
    eta_dot0: np.ndarray,
    inputs: RolloutInputs,
    progress: Callable[[int], None] | None = None,
    row_names: Sequence[str] | None = None,
    *,
    backend: str = "numpy",
    save_rows: np.ndarray | None = None,
    stream: StreamSpec | None = None,
) -> Record:
    """Simulate the formation for ``params.n_steps`` control periods (t = k dt, k = 0 .. T-1).

    ``backend``: "numpy" (the readable reference, this function's loop) or "numba" (the compiled loop of
    :mod:`uuvgrukf.sim.kernels_nb`, equal to it within rounding). ``save_rows``: the rows whose per-step record is
    kept (None: all). ``stream``: accumulate the evaluate metrics in the loop (``Record.metrics``)."""
    B, N, T = params.batch, params.n_vehicles, params.n_steps
    F = N - 1
    assert eta0.shape == (B, N, 5) and eta_dot0.shape == (B, N, 5), (eta0.shape, (B, N, 5))
    assert inputs.broadcast.shape == (T,) and inputs.received.shape == (B, T, F)
    if backend not in BACKENDS:
        raise ValueError(f"sim.backend must be one of {BACKENDS}, got {backend!r}")
    rows = np.arange(B) if save_rows is None else np.asarray(save_rows, dtype=np.int64)
    acc = None if stream is None else new_accumulators(B, F, N)
    link_out = None
    P = int(inputs.broadcast.sum())
    bsteps = np.flatnonzero(inputs.broadcast)
    # the loop writes the acoustic link's decisions into working copies of the mask and the arrival steps
    packets = {"delay_s": np.full((B, P, F), float(inputs.delay_s)),
               "arrival": np.broadcast_to(arrival_steps(bsteps[None, :, None], inputs.delay_s, params.dt),
                                          (B, P, F)).copy()}
    medium_out = None
    if inputs.link is not None or inputs.medium is not None:
        inputs = inputs.replace(received=inputs.received.copy())
        link_out = {"range_m": np.full((B, P, F), np.nan), "snr_db": np.full((B, P, F), np.nan)}
    if inputs.medium is not None:
        packets["cause"] = np.zeros((B, P, F), np.int8)
        packets["relayed"] = np.zeros((B, P, F), bool)
        medium_out = {"pair_cause": np.zeros((B, P, N, N), np.int8), "heard_age_s": np.full((B, P, N, N), np.nan),
                      "believed_sep_m": np.full((B, P, F), np.nan), "true_sep_m": np.full((B, P, F), np.nan)}
    if backend == "numba":
        from uuvgrukf.sim import fast

        prep = fast.Prepared(params, estimator, eta0, eta_dot0, inputs, rows, stream, acc, link_out, packets,
                             medium_out)
        compile_s = prep.run(progress)
        inputs = inputs.replace(received=prep.inputs.received)
        failure = fast.first_failure(prep.state.bad, N)
        if failure is not None:
            b, k, what = failure
            raise NonFiniteStateError(f"non-finite state in {fast.rows_named(row_names, b)}, {what}, at "
                                      f"t = {k * params.dt:.2f} s (unstable gains or inputs?)")
        r = prep.rec
        rec = {"eta": r.eta, "eta_dot": r.eta_dot, "eta_d": r.eta_d, "eta_dot_d": r.eta_dot_d, "u_lin": r.u_lin,
               "tau": r.tau, "saturated": r.saturated, "hat": r.hat}
        extras = {n: r.extra[..., i] for i, n in enumerate(prep.extra_names)}
    else:
        rec, extras = _loop(params, estimator, eta0, eta_dot0, inputs, progress, row_names, rows, stream, acc,
                            link_out, packets, medium_out)
        compile_s = 0.0
    rx = inputs.received[:, inputs.broadcast]
    if link_out is not None:
        link_out["received"] = rx
    packets["received"] = rx
    if medium_out is not None:  # the medium's own working state
        medium_out = {k: v for k, v in medium_out.items() if not k.startswith("_")}
    packets["fused"] = rx & fused_slots(packets["arrival"], T)
    plan_rows = params.plan_rows[rows]
    current = params.plant.current if params.plant.hydro is None else params.plant.hydro.current
    felt = (np.zeros((*rec["eta"].shape[:3], 3)) if current is None
            else at_vehicles(current, rows, rec["eta"][..., 2], params.dt))
    return Record(
        t=np.arange(T) * params.dt, broadcast=inputs.broadcast.copy(), received=inputs.received[rows],
        yaw_cmd=params.plan.yaw_cmd[plan_rows], dive_cmd=params.plan.dive_cmd[plan_rows], extras=extras,
        rows=None if save_rows is None else rows, backend=backend, compile_s=compile_s,
        metrics=None if acc is None else finalise(acc, T, params.dt, int(after_mask(T, params.dt, stream.t0_s).sum())),
        link=link_out, packets=packets, medium=medium_out, current=felt, **rec,
    )


def fused_slots(arrival: np.ndarray, T: int) -> np.ndarray:
    """``(B, P, F)``: the slots a follower fused or closed: arrived within the run and before every newer slot
    (:func:`uuvgrukf.sim.delivery.events` drops a slot when a newer one arrives first or at the same step)."""
    if arrival.shape[1] == 0:
        return np.zeros(arrival.shape, dtype=bool)
    newest_first = np.minimum.accumulate(arrival[:, ::-1], axis=1)[:, ::-1]  # min arrival over slots >= m
    newer = np.concatenate([newest_first[:, 1:], np.full(arrival[:, :1].shape, T)], axis=1)
    return (arrival < T) & (arrival < newer)


def _loop(params, estimator, eta0, eta_dot0, inputs, progress, row_names, rows, stream, acc, link_out, packets,
          medium_out):
    """The numpy reference loop; returns the saved rows' per-step arrays and extras."""
    B, N, T, dt = params.batch, params.n_vehicles, params.n_steps, params.dt
    F = N - 1
    R = rows.size
    every = R == B and np.array_equal(rows, np.arange(B))
    sel = slice(None) if every else rows
    broadcast_index = np.cumsum(inputs.broadcast) - 1  # packet number m at broadcast steps

    rec = {name: np.empty((R, T, N, 5)) for name in ("eta", "eta_dot", "eta_d", "eta_dot_d", "u_lin", "tau")}
    rec["saturated"] = np.empty((R, T, N), dtype=bool)
    hat = np.empty((R, T, F, 10))
    eta, eta_dot = eta0.copy(), eta_dot0.copy()
    W_hat = np.full((B, N, 5, params.controller.centres.shape[0]), params.controller.w0)
    leader0 = np.concatenate([eta[:, 0], eta_dot[:, 0]], -1)
    fusion = Fusion(estimator, leader0, F, np.flatnonzero(inputs.broadcast), inputs.received, inputs.noise,
                    packets["arrival"], inputs.compensate)
    extra_names = tuple(getattr(estimator, "extra_names", ()))
    extra = np.full((R, T, F, len(extra_names)), np.nan) if extra_names else None
    offsets = params.offsets
    d_known = None
    hydro = params.plant.hydro
    current = params.plant.current if hydro is None else hydro.current
    # the rate limit's previous thrust at t = 0: the trim that holds the initial state (u_lin = 0)
    tau = np.zeros((B, N, 5)) if hydro is None else linearising_tau(hydro.nominal, eta, eta_dot, np.zeros((B, N, 5)))
    report_every = max(1, T // 100)
    plan, plan_rows = (params.plan.eta, params.plan.eta_dot, params.plan.eta_ddot), params.plan_rows
    # a kinematic replay's rows: the leader is its plan (its state set to the plan's at every step)
    kin = None if params.plan.kinematic is None else params.plan.kinematic[plan_rows]
    if stream is not None:
        after = after_mask(T, dt, stream.t0_s)
        last_change = stream.last_change[stream.plan_rows]  # (B, T)

    for k in range(T):
        t = k * dt
        plan_eta, plan_dot, plan_ddot = (a[plan_rows, k] for a in plan)
        if kin is not None:
            eta[kin, 0], eta_dot[kin, 0] = plan_eta[kin], plan_dot[kin]
        leader = np.concatenate([eta[:, 0], eta_dot[:, 0]], -1)
        is_bc = bool(inputs.broadcast[k])
        m = int(broadcast_index[k])
        if is_bc and (inputs.link is not None or inputs.medium is not None):  # reception from the positions now
            decide_frame(inputs.link, inputs.medium, m, k, dt, eta[..., :3], inputs.received, link_out, packets,
                         medium_out)  # into the working copies rollout() made
        X_hat = fusion.step(k, leader, m if is_bc else None, m)
        if extra is not None:
            extra[:, k] = estimator.extras(fusion.state)[sel]

        # desired states for control: the leader's plan, followers from their estimate (Eq. 30-31, A7)
        des_eta = np.empty((B, N, 5))
        des_dot = np.empty((B, N, 5))
        des_ddot = np.empty((B, N, 5))
        des_eta[:, 0], des_dot[:, 0], des_ddot[:, 0] = plan_eta, plan_dot, plan_ddot
        true_eta = np.empty((B, N, 5))
        true_dot = np.empty((B, N, 5))
        if F:  # one call: [estimate used for control, true leader for the record]
            both = np.stack([X_hat, np.broadcast_to(leader[:, None], X_hat.shape)], 1)  # (B, 2, F, 10)
            d_eta, d_dot, d_ddot = follower_desired(both, offsets, plan_ddot[:, None, None])
            des_eta[:, 1:], des_dot[:, 1:], des_ddot[:, 1:] = d_eta[:, 0], d_dot[:, 0], d_ddot[:, 0]
            true_eta[:, 1:], true_dot[:, 1:] = d_eta[:, 1], d_dot[:, 1]
        true_eta[:, 0], true_dot[:, 0] = plan_eta, plan_dot

        if params.compensate_current and current is not None:
            d_known = disturbance(current, eta, t)
        u_lin, W_hat = control_step(params.controller, W_hat, eta, eta_dot, des_eta, des_dot, des_ddot, d_known)

        rec["eta"][:, k], rec["eta_dot"][:, k], rec["u_lin"][:, k] = eta[sel], eta_dot[sel], u_lin[sel]
        rec["eta_d"][:, k], rec["eta_dot_d"][:, k] = true_eta[sel], true_dot[sel]
        hat[:, k] = X_hat[sel]
        if not (np.isfinite(u_lin).all() and np.isfinite(X_hat).all()):
            _raise_non_finite(u_lin, X_hat, t, row_names)
        if acc is not None:
            e = follower_errors(eta[:, 1:], eta_dot[:, 1:], true_eta[:, 1:], true_dot[:, 1:])
            diff = X_hat[..., :3] - leader[:, None, :3]
            d = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2])
        eta_k = eta
        eta, eta_dot, tau, saturated = advance(params.plant, eta, eta_dot, u_lin, tau, t, dt, step=k + 1 < T)
        rec["saturated"][:, k] = saturated[sel]
        rec["tau"][:, k] = tau[sel]
        if acc is not None:
            update_accumulators(acc, k, dt, after, stream.band, e, d, eta_k[..., :3], saturated, fusion.fused,
                                last_change[:, k], stream.period, fusion.stamp)
        if progress is not None and (k % report_every == 0 or k == T - 1):
            progress(k + 1)

    extras = {} if extra is None else {n: extra[..., i] for i, n in enumerate(extra_names)}
    return {"hat": hat, **rec}, extras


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

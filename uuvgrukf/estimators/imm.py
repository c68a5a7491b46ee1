"""``imm``: an interacting multiple model estimator over leader motion models (kernel: ``uuvgrukf.kernels.imm``).

The modes are KFs on X = [eta; eta_dot] that differ in their mean transition and Q: ``kinematic`` (MATH
Variant B, RK4 of eta_dot = J(eta) nu_hat with nu_hat held; the ``kf``'s model) and ``cv`` (Variant A,
x <- A x: a straight line at the last inertial velocity); Q per mode is ``kalman.imm_q`` (null: ``kalman.q``
and ``kalman.q_cv``), and the same model may appear twice with different Q (e.g. a high-noise kinematic mode).
The default makes cv the quiet straight-line mode (Q_cv = Q / 2): a change of turn or dive rate, which both
models miss alike, then favours the kinematic mode, and cv gains weight only while the leader flies straight;
with ``q_cv`` (40x Q on positions, 1000x on speeds) cv's wider S won every packet a manoeuvre made
unexpected, and the estimate lagged the turn that followed. Every mode
propagates its covariance with A of MATH Eq. 43. One IMM cycle per broadcast period T_b (``kalman.imm_switch``
is the probability of leaving the current mode per cycle, M = (1 - p) I + p / (n - 1) (1 - I)):

    broadcast step k_b:   received: update every mode with z = packet, R = R_true (as the kf); mu_j from the
                          likelihoods of the wrapped innovations;   lost: x_j, P_j unchanged, mu_j := cbar_j
                          = sum_i M_ij mu_i (the cycle's mode prediction, with no measurement to weigh it)
    step k_b + 1:         interaction (x0_j, P0_j from omega_ij = M_ij mu_i / cbar_j), then
                          nu_hat_j := J^-1(eta0_j) eta0_dot_j
    every step k >= 1:    mode-matched prediction over dt (x_j^- = f_j(x_j), P_j^- = A P_j A^T + Q_j)
    output:               X_hat = sum_j mu_j x_j

The interaction runs once per cycle, not every control step: mixing the modes 40 times between two packets
re-initialises each from the others every 0.1 s, so at the next packet the likelihoods can hardly tell the models
apart and their blend drifts off the turn (in the tuning runs: 250x the kf's RMSE on the spiral at p = 0.2 per
step, -7 to +8 % against kf at p = 0.005 per step, where once per cycle gives +0 to +1 %). A lost packet is a cycle
without a measurement: mu moves to cbar = M^T mu, so through an outage mu relaxes towards the chain's stationary
distribution (uniform for the symmetric M here) instead of freezing at the last posterior, as filterpy's
``IMMEstimator.predict`` without ``update`` would. With one
mode the IMM is the kf exactly (mixing is the identity and mu = 1). The coasting rule is the Kalman family's: more
than ``max_coast_steps`` without a received packet, every mode's mean (hence X_hat) is a stopped leader at its held
pose (rates zero) while P keeps growing.

Shapes: x ``(B, F, n, 10)``, P ``(B, F, n, 10, 10)``, nu ``(B, F, n, 5)``, mu ``(B, F, n)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.config import KalmanConfig
from uuvgrukf.estimators.base import StepInputs
from uuvgrukf.estimators.strategies import stopped
from uuvgrukf.kernels import imm, kalman
from uuvgrukf.state import expand_groups

IMM_MODELS = kalman.TRANSITIONS  # the mean transitions a mode may use


@dataclass(frozen=True)
class IMMBelief:
    x: np.ndarray  # (B, F, n, 10) mode-conditioned means
    P: np.ndarray  # (B, F, n, 10, 10)
    nu: np.ndarray  # (B, F, n, 5) body velocity held by the kinematic modes
    mu: np.ndarray  # (B, F, n) mode probabilities
    since: np.ndarray  # (B, F) steps since the last received packet
    interact: np.ndarray  # (B, F) bool: the previous step fused a slot, so this step starts a new IMM cycle


def mode_labels(models: list[str]) -> tuple[str, ...]:
    """One label per mode: the model name, numbered (``kinematic0``, ``kinematic1``) where a model repeats."""
    return tuple(m if models.count(m) == 1 else f"{m}{i}" for i, m in enumerate(models))


def imm_params(k: KalmanConfig, dt: float) -> imm.IMMParams:
    """The mode bank of ``kalman.imm_*``: per mode its mean transition, A of Eq. 43 and Q (``imm_q`` or the
    model's KF Q), and M from ``imm_switch``."""
    A = kalman.transition_matrix(dt)
    qs = k.imm_q if k.imm_q is not None else [k.q if m == "kinematic" else k.q_cv for m in k.imm_models]
    n = len(k.imm_models)
    if len(qs) != n:
        raise ValueError(f"kalman.imm_q has {len(qs)} entries for {n} kalman.imm_models")
    return imm.IMMParams(
        names=mode_labels(list(k.imm_models)),
        means=tuple(kalman.mean_transition(m, A, dt) for m in k.imm_models),
        A=np.broadcast_to(A, (n, 10, 10)).copy(),
        Q=np.stack([np.diag(expand_groups(q)) for q in qs]),
        M=imm.switch_matrix(n, k.imm_switch),
    )


class IMM:
    """The batched IMM of the module docstring; ``extra_names`` / :meth:`extras` give mu per step."""

    name = "imm"

    def __init__(
        self,
        params: imm.IMMParams,
        P0: np.ndarray,
        R_true: np.ndarray,
        mu0: np.ndarray | None = None,
        max_coast_steps: int | None = None,
    ) -> None:
        self.params, self.P0, self.R_true, self.max_coast_steps = params, P0, R_true, max_coast_steps
        self.mu0 = np.full(params.n, 1.0 / params.n) if mu0 is None else np.asarray(mu0, dtype=float) / np.sum(mu0)
        self.extra_names = tuple(f"imm_p_{label}" for label in params.names)

    def init(self, leader0: np.ndarray, n_followers: int) -> IMMBelief:
        B, n = leader0.shape[0], self.params.n
        x = np.broadcast_to(leader0[:, None, None, :], (B, n_followers, n, 10)).copy()
        return IMMBelief(
            x=x,
            P=np.broadcast_to(self.P0, (B, n_followers, n, 10, 10)).copy(),
            nu=kalman.nu_from_state(x),
            mu=np.broadcast_to(self.mu0, (B, n_followers, n)).copy(),
            since=np.zeros((B, n_followers), dtype=np.int64),
            interact=np.zeros((B, n_followers), dtype=bool),
        )

    def step(self, b: IMMBelief, inputs: StepInputs) -> tuple[IMMBelief, np.ndarray]:
        x, P, nu, mu, since = b.x, b.P, b.nu, b.mu, b.since
        if inputs.k >= 1:
            since = since + 1
            if b.interact.any():
                xi, Pi = imm.interact(x, P, mu, self.params.M)
                nui = kalman.nu_from_state(xi)
                on = b.interact
                x, P = np.where(on[..., None, None], xi, x), np.where(on[..., None, None, None], Pi, P)
                nu = np.where(on[..., None, None], nui, nu)
            x, P = imm.predict(x, P, nu, self.params)
            if self.max_coast_steps is not None:
                coasting = since > self.max_coast_steps
                x = np.where(coasting[..., None, None], stopped(b.x), x)  # a stopped leader; P keeps growing
        if inputs.broadcast:
            x, P, mu = imm.update(x, P, mu, self.params.M, inputs.packet, inputs.received, self.R_true)
            since = np.where(inputs.received, 0, since)
        X_hat, _ = imm.combine(x, None, mu)
        interact = np.full(since.shape, inputs.broadcast)
        return IMMBelief(x=x, P=P, nu=nu, mu=mu, since=since, interact=interact), X_hat

    def extras(self, b: IMMBelief) -> np.ndarray:
        """The mode probabilities, one column per ``extra_names`` entry. Shapes: ``-> (B, F, n)``."""
        return b.mu

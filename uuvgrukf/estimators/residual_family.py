"""``gru``, ``gru_kf`` and ``hybrid`` with the residual predictor (:mod:`uuvgrukf.predictor.residual`).

Every row runs the kf itself (same predict, same update with the packets, same coasting rule), so the
estimate is the kf's mean plus a correction that never enters the filter:

    X_hat(t) = x_kf(t) + c(tau),  tau = time since the last received packet.

At the first lost broadcast of an outage (tau = T_b) the GRU predicts, once, from the flagged history that
ends at the last received packet, the kinematic prediction's residuals rho_j at the horizons h_j = j T_b
(j = 1..H). x_kf is that kinematic prediction (Variant B from the packet), so the corrections are
c_j = R_z(psi_a) [g_j * rho_j] (anchor heading psi_a, per component ``*``) with

    gru:     g_j = 1                                  (the GRU's prediction replaces the kinematic one)
    gru_kf:  g_j = a_j                                (predictor.gain=calibrated, the default: the validation
                                                       least-squares slope of the true residual on the
                                                       predicted one, clipped to [0, 1])
             g_j = Q_j / (Q_j + R_j)                  (predictor.gain=qr: the Kalman gain of a GRU measurement
                                                       with noise R_j on a prior whose error is the kinematic
                                                       model's own, Q_j)
    hybrid:  g_j = a_j (a_j rho_j)^2 / ((a_j rho_j)^2 + s_j^2)
                                                      (a shrinkage gate on the calibrated residual a_j rho_j,
                                                       a_j = 1 under qr: a correction that is small against its
                                                       own error s_j^2 -- R_calibrated (R_j under qr), or the
                                                       variance head's prediction -- is shrunk towards 0, so a
                                                       leader the kinematic model already predicts, the steady
                                                       spiral, keeps the kf's estimate; a large predicted
                                                       residual, a manoeuvre, passes nearly whole)

Between horizons c is interpolated linearly in tau (c = 0 before the loss is known, c_H beyond H T_b), so the
estimate does not jump between broadcasts. With a predictor that outputs zero every mode is the kf exactly.
The history holds packets and kinematic fills of lost slots with their flags, never an estimate. While the kf
coasts (``max_coast_steps``) the estimate is a stopped leader: the correction is held at its value when the coast
began (tau capped there) and the rates of X_hat are zero.
Shapes: belief ``(B, F, ...)``; history ``(B, F, L, 10)``; corrections ``(B, F, H, 10)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from uuvgrukf.estimators.base import StepInputs
from uuvgrukf.estimators.kf_backends import KFBackend
from uuvgrukf.estimators.strategies import stopped
from uuvgrukf.kernels.kalman import nu_from_state
from uuvgrukf.predictor.residual import from_frame, kinematic

MODES = ("gru", "gru_kf", "hybrid")


@dataclass(frozen=True)
class ResidualBelief:
    x: np.ndarray  # (B, F, 10) the kf's mean
    P: np.ndarray  # (B, F, 10, 10)
    nu: np.ndarray  # (B, F, 5)
    since: np.ndarray  # (B, F) steps since the last received packet
    history: np.ndarray  # (B, F, L, 10) packets and kinematic fills
    flags: np.ndarray  # (B, F, L) received
    count: np.ndarray  # (B, F) slots in the history so far
    corrections: np.ndarray  # (B, F, H, 10) c_1..c_H of the current outage (world frame)
    predicted: np.ndarray  # (B, F) the current outage has corrections


class ResidualFamily:
    """Rows of ``modes`` on the kf with the residual predictor's corrections."""

    name = "residual"

    def __init__(self, modes: list[str], backend: KFBackend, P0: np.ndarray, R_true: np.ndarray, predictor,
                 dt: float, max_coast_steps: int | None = None) -> None:
        unknown = sorted(set(modes) - set(MODES))
        if unknown:
            raise ValueError(f"unknown residual-family mode {unknown[0]!r}")
        self.modes = np.asarray(modes)
        self.backend, self.P0, self.R_true, self.predictor, self.dt = backend, P0, R_true, predictor, dt
        self.max_coast_steps = max_coast_steps
        self.L = predictor.history_length
        self.H = len(predictor.horizons_s)
        self.slot = round(predictor.sample_period_s / dt)  # steps per broadcast slot
        self.gains = np.asarray(predictor.gains)  # (H, 10)
        self.scale = np.asarray(getattr(predictor, "scale", np.ones_like(self.gains)))  # hybrid's a_j
        self.noise = np.asarray(getattr(predictor, "noise", predictor.R))  # hybrid's s_j^2 without a variance head

    def init(self, leader0: np.ndarray, n_followers: int) -> ResidualBelief:
        B = leader0.shape[0]
        x = np.repeat(leader0[:, None, :], n_followers, axis=1)
        zeros = np.zeros((B, n_followers), dtype=np.int64)
        return ResidualBelief(
            x=x, P=np.broadcast_to(self.P0, (B, n_followers, 10, 10)).copy(), nu=nu_from_state(x), since=zeros,
            history=np.zeros((B, n_followers, self.L, 10)), flags=np.zeros((B, n_followers, self.L), dtype=bool),
            count=zeros.copy(), corrections=np.zeros((B, n_followers, self.H, 10)),
            predicted=np.zeros((B, n_followers), dtype=bool),
        )

    def _gain(self, rho: np.ndarray, var: np.ndarray | None, rows: np.ndarray) -> np.ndarray:
        """g_j per predicted row ``(M, H, 10)`` from the rows' modes."""
        mode = self.modes[rows][:, None, None]
        noise = self.noise if var is None else var
        scaled = self.scale * rho
        gate = self.scale * scaled**2 / (scaled**2 + noise)
        return np.where(mode == "gru", 1.0, np.where(mode == "gru_kf", self.gains, gate))

    def _predict(self, b: ResidualBelief, need: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corrections for the followers that start an outage with a full history (one GRU call)."""
        corrections, predicted = b.corrections.copy(), b.predicted.copy()
        predicted[need] = False
        ready = need & (b.count >= self.L)
        if ready.any():
            window, flags = b.history[ready], b.flags[ready]
            rho, var = self.predictor.predict(window, flags)
            rows = np.nonzero(ready)[0]
            corrections[ready] = from_frame(self._gain(rho, var, rows) * rho, window[:, -1, None, 4])
            predicted[ready] = True
        return corrections, predicted

    def _correction(self, b: ResidualBelief, since: np.ndarray) -> np.ndarray:
        """c(tau) interpolated between the horizons: 0 before a prediction, c_H beyond the last horizon."""
        j = np.clip(since / self.slot, 1.0, float(self.H))  # horizon index in [1, H]
        lo = np.floor(j).astype(np.int64)
        hi = np.minimum(lo + 1, self.H)
        w = (j - lo)[..., None]
        c_lo = np.take_along_axis(b.corrections, (lo - 1)[..., None, None], 2)[:, :, 0]
        c_hi = np.take_along_axis(b.corrections, (hi - 1)[..., None, None], 2)[:, :, 0]
        c = (1.0 - w) * c_lo + w * c_hi
        return np.where(b.predicted[..., None], c, 0.0)

    def step(self, b: ResidualBelief, inputs_: StepInputs) -> tuple[ResidualBelief, np.ndarray]:
        x, P, since = b.x, b.P, b.since
        if inputs_.k >= 1:
            since = since + 1
            x, P = self.backend.predict(x, P, b.nu)
            if self.max_coast_steps is not None:
                x = np.where((since > self.max_coast_steps)[..., None], stopped(b.x), x)  # the kf's coasting rule
        if inputs_.broadcast:
            received = inputs_.received
            x, P = self.backend.update(x, P, inputs_.packet, received, self.R_true)
            first_loss = ~received & b.flags[:, :, -1] & (b.count > 0)  # the slot before was received
            corrections, predicted = self._predict(b, first_loss)
            predicted = predicted & ~received
            fill = np.where((b.count > 0)[..., None],
                            kinematic(b.history[:, :, -1], self.predictor.sample_period_s, self.dt), x)
            sample = np.where(received[..., None], inputs_.packet, fill)
            since = np.where(received, 0, since)
            b = ResidualBelief(
                x=x, P=P, nu=nu_from_state(x), since=since,
                history=np.concatenate([b.history[:, :, 1:], sample[:, :, None]], axis=2),
                flags=np.concatenate([b.flags[:, :, 1:], received[:, :, None]], axis=2),
                count=np.minimum(b.count + 1, self.L), corrections=corrections, predicted=predicted,
            )
        else:
            b = replace(b, x=x, P=P, since=since)
        if self.max_coast_steps is None:
            return b, x + self._correction(b, since)
        coasting = since > self.max_coast_steps
        X_hat = x + self._correction(b, np.minimum(since, self.max_coast_steps))
        return b, np.where(coasting[..., None], stopped(X_hat), X_hat)

"""The plant every vehicle is: mode FL (MATH Eq. 6, the default) or mode NL (``plant=hydro``, MATH §2.6).

Mode FL: eta_dot = v,  v_dot = u_lin + Delta(v, t) + d(eta, t), per vehicle and DOF (the model uncertainty of
MATH S2 and the current disturbance of §2.6), integrated with RK4 over one control period with u_lin held.
Mode NL: the hydrodynamic model of :mod:`uuvgrukf.kernels.hydro` driven through the linearising law with
nominal parameters; the S2 term, if configured, adds on top. :func:`advance` is the one entry the rollout calls.
Shapes: state ``(B, N, 5)`` each; per-episode parameters ``(B,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.kernels.current import CurrentParams, disturbance
from uuvgrukf.kernels.hydro import HydroParams, hydro_step, thrust


@dataclass(frozen=True)
class PlantParams:
    damping: float  # velocity-proportional uncertainty coefficient (S2)
    amplitude: float  # amplitude of the slow term [m/s^2] (S2)
    frequency: float  # its angular frequency [rad/s]
    sin_weights: np.ndarray  # (5,)
    cos_weights: np.ndarray  # (5,)
    phase: np.ndarray  # (B,) per-episode phase [rad]
    current: CurrentParams | None  # None: no current (mode FL's d; mode NL has its own in ``hydro``)
    substeps: int = 1
    hydro: HydroParams | None = None  # None: mode FL

    @property
    def lumped(self) -> bool:
        """Whether the S2 term is non-zero (mode NL skips it otherwise)."""
        return self.damping != 0.0 or self.amplitude != 0.0

    @property
    def sin_amp(self) -> np.ndarray:
        return self.amplitude * self.sin_weights

    @property
    def cos_amp(self) -> np.ndarray:
        return self.amplitude * self.cos_weights


def uncertainty(p: PlantParams, eta_dot: np.ndarray, t: float) -> np.ndarray:
    """Delta = -damping eta_dot + A [w_s sin(omega t + phase) + w_c cos(omega t + phase)] (MATH S2)."""
    arg = p.frequency * t + p.phase  # (B,)
    slow = np.sin(arg)[:, None, None] * p.sin_amp + np.cos(arg)[:, None, None] * p.cos_amp
    return slow - p.damping * eta_dot


def acceleration(p: PlantParams, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray, t: float) -> np.ndarray:
    """v_dot = u_lin + Delta + d (MATH Eq. 6)."""
    a = u_lin + uncertainty(p, eta_dot, t)
    if p.current is not None:
        a = a + disturbance(p.current, eta, t)
    return a


def plant_step(
    p: PlantParams, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray, t: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Advance (eta, eta_dot) from t to t + dt with ``p.substeps`` RK4 sub-steps, u_lin held."""
    h = dt / p.substeps
    for i in range(p.substeps):
        ti = t + i * h
        k1x, k1v = eta_dot, acceleration(p, eta, eta_dot, u_lin, ti)
        k2x = eta_dot + 0.5 * h * k1v
        k2v = acceleration(p, eta + 0.5 * h * k1x, k2x, u_lin, ti + 0.5 * h)
        k3x = eta_dot + 0.5 * h * k2v
        k3v = acceleration(p, eta + 0.5 * h * k2x, k3x, u_lin, ti + 0.5 * h)
        k4x = eta_dot + h * k3v
        k4v = acceleration(p, eta + h * k3x, k4x, u_lin, ti + h)
        eta = eta + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        eta_dot = eta_dot + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return eta, eta_dot


def advance(
    p: PlantParams, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray, tau_prev: np.ndarray, t: float,
    dt: float, step: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control period of either mode: (eta, eta_dot) at t + dt, the applied tau ``(B, N, 5)`` and the
    saturation flag ``(B, N)`` at t. Mode FL applies u_lin exactly (tau NaN, never saturated); mode NL computes
    tau with the nominal law, limits it (rate against ``tau_prev``) and integrates the true model.
    ``step=False``: tau and the flag only (the last recorded step)."""
    if p.hydro is None:
        tau = np.full(u_lin.shape, np.nan)
        saturated = np.zeros(u_lin.shape[:-1], dtype=bool)
        if step:
            eta, eta_dot = plant_step(p, eta, eta_dot, u_lin, t, dt)
        return eta, eta_dot, tau, saturated
    tau, saturated = thrust(p.hydro, eta, eta_dot, u_lin, tau_prev, dt)
    if step:
        extra = (lambda xd, ti: uncertainty(p, xd, ti)) if p.lumped else None
        eta, eta_dot, stages = hydro_step(p.hydro, eta, eta_dot, u_lin, tau, t, dt, p.substeps, extra)
        saturated = saturated | stages
    return eta, eta_dot, tau, saturated

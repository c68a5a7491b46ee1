"""The feedback-linearised plant (MATH Eq. 6, mode FL) and its model uncertainty (MATH S2).

eta_dot = v,  v_dot = u_lin + Delta(v, t) + d(eta, t), per vehicle and DOF, integrated with RK4 over one control
period with u_lin held (zero-order hold).
Shapes: state ``(B, N, 5)`` each; per-episode parameters ``(B,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.kernels.current import CurrentParams, disturbance


@dataclass(frozen=True)
class PlantParams:
    damping: float  # velocity-proportional uncertainty coefficient (S2)
    amplitude: float  # amplitude of the slow term [m/s^2] (S2)
    frequency: float  # its angular frequency [rad/s]
    sin_weights: np.ndarray  # (5,)
    cos_weights: np.ndarray  # (5,)
    phase: np.ndarray  # (B,) per-episode phase [rad]
    current: CurrentParams | None  # None: no current
    substeps: int = 1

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

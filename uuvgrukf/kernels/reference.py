"""The leader's spiral-dive plan and its derivatives (MATH S1), generalised to any start pose and turn sign.

Heading psi(t) = psi0 + r t; horizontal velocity U [cos psi, sin psi] with U = R_t |r|; the centre is fixed so
that the plan starts at (x0, y0). For psi0 = 0, x0 = y0 = 0 this is MATH S1 exactly:
x = R_t sin(r t), y = R_t (1 - cos(r t)), z = z0 + w_z t, theta = -atan(w_z / U), psi = r t.
Shapes: parameters ``(B,)``, time scalar; outputs ``(B, 5)`` each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpiralPlan:
    radius: np.ndarray  # R_t [m], (B,)
    yaw_rate: np.ndarray  # r [rad/s], signed, (B,)
    dive_rate: np.ndarray  # w_z [m/s], (B,)
    x0: np.ndarray  # start north [m]
    y0: np.ndarray  # start east [m]
    z0: np.ndarray  # start depth [m]
    psi0: np.ndarray  # start heading [rad]
    pitch_on_path: bool = True

    @property
    def speed(self) -> np.ndarray:
        """Planned horizontal speed U = R_t |r| [m/s]."""
        return self.radius * np.abs(self.yaw_rate)

    @property
    def pitch(self) -> np.ndarray:
        """theta_1d = -atan(w_z / U) (MATH S1), or 0 with ``pitch_on_path=False``."""
        if not self.pitch_on_path:
            return np.zeros_like(self.radius)
        return -np.arctan(self.dive_rate / self.speed)


def plan_at(plan: SpiralPlan, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(eta_d, eta_dot_d, eta_ddot_d) of the plan at time ``t`` (MATH S1)."""
    r = plan.yaw_rate
    rho = plan.speed / r  # signed turn radius U / r
    psi = plan.psi0 + r * t
    s, c, s0, c0 = np.sin(psi), np.cos(psi), np.sin(plan.psi0), np.cos(plan.psi0)
    zero = np.zeros_like(psi)
    eta = np.stack(
        [plan.x0 + rho * (s - s0), plan.y0 - rho * (c - c0), plan.z0 + plan.dive_rate * t, plan.pitch, psi], -1
    )
    U = plan.speed
    eta_dot = np.stack([U * c, U * s, plan.dive_rate + zero, zero, r + zero], -1)
    eta_ddot = np.stack([-U * r * s, U * r * c, zero, zero, zero], -1)
    return eta, eta_dot, eta_ddot

"""Ocean current (MATH Eq. 3-5) and the disturbance it exerts on the linearised plant (MATH §2.6).

V_c^n = V_c(t) [cos a cos b, sin b, sin a cos b]  (Eq. 3), V_c(t) = V (1 + eps sin(omega t)),
nu_c = J1^T V_c^n (Eq. 4), d = [J1 K_c J1^T V_c^n; 0; 0] with K_c = diag(1 / T_u, 1 / T_v, 1 / T_w) (§2.6).
Shapes: per-episode parameters ``(B,)``; vehicle attitude ``(B, N)``; outputs ``(B, 3)`` / ``(B, N, 5)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CurrentParams:
    base: np.ndarray  # V [cos a cos b, sin b, sin a cos b]: the mean current V_c^n [m/s], (B, 3)
    variation: float  # eps
    frequency: float  # omega [rad/s]
    gains: np.ndarray  # K_c diagonal [1/s], (3,)


def make_current(
    speed: np.ndarray, direction: np.ndarray, vertical: np.ndarray, variation: float, frequency: float,
    gains: np.ndarray,
) -> CurrentParams:
    """Current parameters from per-episode speed V, direction beta_c and vertical angle alpha_c (Eq. 3)."""
    ca, sa, cb, sb = np.cos(vertical), np.sin(vertical), np.cos(direction), np.sin(direction)
    base = np.asarray(speed, float)[:, None] * np.stack([ca * cb, sb, sa * cb], -1)
    return CurrentParams(base=base, variation=variation, frequency=frequency, gains=np.asarray(gains, float))


def current_ned(p: CurrentParams, t: float) -> np.ndarray:
    """Inertial current velocity V_c^n(t) = V (1 + eps sin(omega t)) [...] (MATH Eq. 3), ``(B, 3)``."""
    return (1.0 + p.variation * math.sin(p.frequency * t)) * p.base


def disturbance(p: CurrentParams, eta: np.ndarray, t: float) -> np.ndarray:
    """d = [J1 K_c J1^T V_c^n; 0; 0] for every vehicle (MATH §2.6), ``(B, N, 5)``.

    J1 = R_z(psi) R_y(theta), so J1^T and J1 are applied as two planar rotations each (fewer array ops).
    """
    vc = current_ned(p, t)
    vx, vy, vz = (vc[:, None, i] for i in range(3))  # V_c^n, (B, 1) each
    th, ps = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    a = cp * vx + sp * vy  # R_z^T: horizontal current in the heading frame
    vb = cp * vy - sp * vx
    ub = ct * a - st * vz  # R_y^T: body frame, nu_c = J1^T V_c^n (MATH Eq. 4)
    wb = st * a + ct * vz
    ub, vb, wb = p.gains[0] * ub, p.gains[1] * vb, p.gains[2] * wb  # K_c nu_c
    a = ct * ub + st * wb  # back with R_y, then R_z: J1 (K_c nu_c)
    out = np.zeros(eta.shape)
    out[..., 0] = cp * a - sp * vb
    out[..., 1] = sp * a + cp * vb
    out[..., 2] = ct * wb - st * ub
    return out

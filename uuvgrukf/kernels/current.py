"""Ocean current (MATH Eq. 3-5) and the disturbance it exerts on the linearised plant (MATH §2.6).

V_c^n = V_c(t) [cos a cos b, sin b, sin a cos b]  (Eq. 3), V_c(t) = V (1 + eps sin(omega t)),
nu_c = J1^T V_c^n (Eq. 4), d = [J1 K_c J1^T V_c^n; 0; 0] with K_c = diag(1 / T_u, 1 / T_v, 1 / T_w) (§2.6).
Shapes: per-episode parameters ``(B,)``; vehicle attitude ``(B, N)``; outputs ``(B, 3)`` / ``(B, N, 5)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CurrentParams:
    speed: np.ndarray  # mean V_c [m/s], (B,)
    direction: np.ndarray  # beta_c [rad], (B,)
    vertical: np.ndarray  # alpha_c [rad], (B,)
    variation: float  # eps
    frequency: float  # omega [rad/s]
    gains: np.ndarray  # K_c diagonal [1/s], (3,)


def current_ned(p: CurrentParams, t: float) -> np.ndarray:
    """Inertial current velocity V_c^n at ``t`` (MATH Eq. 3), ``(B, 3)``."""
    V = p.speed * (1.0 + p.variation * np.sin(p.frequency * t))
    ca, sa, cb, sb = np.cos(p.vertical), np.sin(p.vertical), np.cos(p.direction), np.sin(p.direction)
    return V[:, None] * np.stack([ca * cb, sb, sa * cb], -1)


def disturbance(p: CurrentParams, eta: np.ndarray, t: float) -> np.ndarray:
    """d = [J1 K_c J1^T V_c^n; 0; 0] for every vehicle (MATH §2.6), ``(B, N, 5)``."""
    vc = current_ned(p, t)[:, None, :]  # (B, 1, 3)
    th, ps = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    # nu_c = J1^T V_c^n (MATH Eq. 4)
    ub = cp * ct * vc[..., 0] + sp * ct * vc[..., 1] - st * vc[..., 2]
    vb = -sp * vc[..., 0] + cp * vc[..., 1]
    wb = cp * st * vc[..., 0] + sp * st * vc[..., 1] + ct * vc[..., 2]
    ub, vb, wb = p.gains[0] * ub, p.gains[1] * vb, p.gains[2] * wb
    out = np.zeros(eta.shape)
    out[..., 0] = cp * ct * ub - sp * vb + cp * st * wb  # J1 (K_c nu_c)
    out[..., 1] = sp * ct * ub + cp * vb + sp * st * wb
    out[..., 2] = -st * ub + ct * wb
    return out

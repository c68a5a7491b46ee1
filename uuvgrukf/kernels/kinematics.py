"""5-DOF kinematics with roll dropped (MATH §1, Eq. 1).

eta = [x, y, z, theta, psi] (NED, rad), nu = [u, v, w, q, r] (body FRD), eta_dot = J(eta) nu.
Shapes: any leading batch axes ``(...)``; vectors ``(..., 5)``, matrices ``(..., 5, 5)``.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Smallest signed angle, in [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def rot_z(psi: np.ndarray) -> np.ndarray:
    """Planar rotation R_z(psi), shape ``(..., 2, 2)``."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def J1(theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Linear-velocity rotation body -> NED for phi = 0 (MATH Eq. 1), shape ``(..., 3, 3)``."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    zero = np.zeros_like(ct)
    return np.stack(
        [
            np.stack([cp * ct, -sp, cp * st], -1),
            np.stack([sp * ct, cp, sp * st], -1),
            np.stack([-st, zero, ct], -1),
        ],
        -2,
    )


def J(eta: np.ndarray) -> np.ndarray:
    """J(eta) = blkdiag(J1(theta, psi), diag(1, 1/cos theta)) (MATH Eq. 1), shape ``(..., 5, 5)``."""
    eta = np.asarray(eta, dtype=float)
    theta, psi = eta[..., 3], eta[..., 4]
    out = np.zeros(eta.shape[:-1] + (5, 5))
    out[..., :3, :3] = J1(theta, psi)
    out[..., 3, 3] = 1.0
    out[..., 4, 4] = 1.0 / np.cos(theta)
    return out


def J_inv(eta: np.ndarray) -> np.ndarray:
    """J^-1(eta) = blkdiag(J1^T, diag(1, cos theta)) (MATH Eq. 1)."""
    eta = np.asarray(eta, dtype=float)
    theta, psi = eta[..., 3], eta[..., 4]
    out = np.zeros(eta.shape[:-1] + (5, 5))
    out[..., :3, :3] = np.swapaxes(J1(theta, psi), -1, -2)
    out[..., 3, 3] = 1.0
    out[..., 4, 4] = np.cos(theta)
    return out


def body_to_ned(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """eta_dot = J(eta) nu without forming J (MATH Eq. 1, 44). Shapes: ``(..., 5), (..., 5) -> (..., 5)``."""
    theta, psi = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    u, v, w, q, r = (nu[..., i] for i in range(5))
    return np.stack(
        [cp * ct * u - sp * v + cp * st * w, sp * ct * u + cp * v + sp * st * w, -st * u + ct * w, q, r / ct],
        -1,
    )


def ned_to_body(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """nu = J^-1(eta) eta_dot without forming J^-1. Shapes: ``(..., 5), (..., 5) -> (..., 5)``."""
    theta, psi = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    xd, yd, zd, thd, psd = (eta_dot[..., i] for i in range(5))
    return np.stack(
        [
            cp * ct * xd + sp * ct * yd - st * zd,
            -sp * xd + cp * yd,
            cp * st * xd + sp * st * yd + ct * zd,
            thd,
            psd * ct,
        ],
        -1,
    )

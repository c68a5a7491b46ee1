"""Backstepping sliding-mode control with RBF compensation (MATH Eq. 7-29), per vehicle and DOF.

e1 = x - x_d (Eq. 7, angles wrapped), e2 = e1_dot + c1 e1 (Eq. 10), s = k e1 + e2 (Eq. 12),
u_lin = x_ddot_d - (k + c1) e1_dot - Delta_hat - h [s + beta sw(s / phi)] (Eq. 21, A3), Delta_hat = W_hat^T h(x)
(Eq. 20) with a per-DOF Gaussian RBF on x = [e1_j, e1_dot_j] (Eq. 18, A2), and the adaptive law
W_hat_dot = gamma (h(x) s - sigma W_hat) (Eq. 27, A5), Euler-integrated over the control period. With ``rbf``
off (the ablation) Delta_hat = 0 and W_hat stays as it is.
Shapes: states ``(B, N, 5)``, weights ``(B, N, 5, m)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from uuvgrukf.kernels.kinematics import wrap_angle
from uuvgrukf.state import ETA_ANGLES

SWITCHING: dict[str, Callable[[np.ndarray], np.ndarray]] = {  # sw(z) with z = s / phi (MATH A3)
    "sat": lambda z: np.clip(z, -1.0, 1.0),  # boundary layer
    "tanh": np.tanh,  # smooth
    "sign": np.sign,  # the paper-literal sgn(s) (phi > 0 leaves the sign unchanged)
}


@dataclass(frozen=True)
class ControllerParams:
    c1: float
    k: float
    h: float
    beta: float
    phi: float
    switching: str  # "sat" | "tanh" | "sign", resolved once to ``switch_fn``
    centres: np.ndarray  # (m,) RBF centres c (the same value on both inputs)
    width: float  # b
    gamma: float
    sigma: float
    dt: float  # control period T
    w0: float = 0.02  # initial RBF weights (FROM-SOURCE)
    rbf: bool = True  # False: no RBF compensation (Delta_hat = 0, no adaptation)

    switch_fn: Callable[[np.ndarray], np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.h * (self.c1 + self.k) > 0.25:  # |Q| > 0, MATH Eq. 17
            raise ValueError(f"h*(c1 + k) = {self.h * (self.c1 + self.k)} violates h*(c1 + k) > 1/4")
        if self.switching not in SWITCHING:
            raise ValueError(f"switching must be one of {tuple(SWITCHING)}, got {self.switching!r}")
        object.__setattr__(self, "switch_fn", SWITCHING[self.switching])


def rbf_features(p: ControllerParams, e1: np.ndarray, e1_dot: np.ndarray) -> np.ndarray:
    """h_j(x) = exp(-||x - c_j||^2 / (2 b^2)) on x = [e1, e1_dot] per DOF (MATH Eq. 18), ``(..., 5, m)``."""
    d2 = (e1[..., None] - p.centres) ** 2 + (e1_dot[..., None] - p.centres) ** 2
    return np.exp(-d2 / (2.0 * p.width**2))


def switch(p: ControllerParams, s: np.ndarray) -> np.ndarray:
    """sw(s / phi) of MATH A3 with the function chosen once at construction."""
    return p.switch_fn(s / p.phi)


def control_step(
    p: ControllerParams,
    W_hat: np.ndarray,
    eta: np.ndarray,
    eta_dot: np.ndarray,
    eta_d: np.ndarray,
    eta_dot_d: np.ndarray,
    eta_ddot_d: np.ndarray,
    d_known: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One control period: returns (u_lin, W_hat_next). ``d_known`` is subtracted only under MATH A4's option."""
    e1 = eta - eta_d  # tracking error, Eq. 7
    e1[..., ETA_ANGLES] = wrap_angle(e1[..., ETA_ANGLES])
    e1_dot = eta_dot - eta_dot_d
    kc = p.k + p.c1
    s = kc * e1 + e1_dot  # s = k e1 + e2, e2 = e1_dot + c1 e1 (Eq. 10, 12)
    if p.rbf:
        hx = rbf_features(p, e1, e1_dot)
        Delta_hat = np.einsum("...jm,...jm->...j", W_hat, hx)  # Eq. 20
        u_lin = eta_ddot_d - kc * e1_dot - Delta_hat - p.h * (s + p.beta * switch(p, s))  # Eq. 21
        W_next = W_hat + p.dt * p.gamma * (hx * s[..., None] - p.sigma * W_hat)  # Eq. 27
    else:  # Eq. 16 with the boundary layer (A3), no compensation
        u_lin = eta_ddot_d - kc * e1_dot - p.h * (s + p.beta * switch(p, s))
        W_next = W_hat
    if d_known is not None:
        u_lin = u_lin - d_known
    return u_lin, W_next

"""Batched Kalman filter on the leader state X = [eta; eta_dot] (MATH §4.3, §4.4, Eq. 37-45).

filterpy's names inside (x, P, A, Q, H, R, K, y, S); any leading batch axes ``(...)``, e.g. (episodes,
followers). Variant B (default) propagates the mean by integrating eta_dot = J(eta) nu_hat with nu_hat held;
Variant A is the literal constant-velocity x <- A x. The covariance always uses A of Eq. 43.
Shapes: x ``(..., 10)``, P ``(..., 10, 10)``, nu_hat ``(..., 5)``, z ``(..., 10)``, use ``(...)`` bool.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from uuvgrukf.kernels.kinematics import body_to_ned, ned_to_body, wrap_angle
from uuvgrukf.state import ANGLES

DIM_X = 10
TRANSITIONS = ("kinematic", "cv")


def transition_matrix(dt: float) -> np.ndarray:
    """A = [[I5, dt I5], [0, I5]] (MATH Eq. 43). Shapes: ``() -> (10, 10)``."""
    A = np.eye(DIM_X)
    A[:5, 5:] = dt * np.eye(5)
    return A


def propagate_mean_kinematic(x: np.ndarray, nu_hat: np.ndarray, dt: float, substeps: int = 1) -> np.ndarray:
    """Variant B mean (MATH §4.4): RK4 of eta_dot = J(eta) nu_hat over dt, then eta_dot = J(eta_prior) nu_hat.

    nu_hat is held over the period; ``substeps`` RK4 steps of dt / substeps.
    Shapes: ``(..., 10), (..., 5) -> (..., 10)``.
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    x = np.asarray(x, dtype=float)
    nu_hat = np.asarray(nu_hat, dtype=float)
    h = dt / substeps
    eta = x[..., :5]
    for _ in range(substeps):
        # RK4 on eta_dot = J(eta) nu_hat (MATH Eq. 44)
        k1 = body_to_ned(eta, nu_hat)
        k2 = body_to_ned(eta + 0.5 * h * k1, nu_hat)
        k3 = body_to_ned(eta + 0.5 * h * k2, nu_hat)
        k4 = body_to_ned(eta + h * k3, nu_hat)
        eta = eta + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    eta_dot = body_to_ned(eta, np.broadcast_to(nu_hat, eta.shape))
    return np.concatenate([eta, eta_dot], axis=-1)


def propagate_mean_cv(x: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Variant A mean x <- A x (MATH Eq. 39, 43). Shapes: ``(..., 10), (10, 10) -> (..., 10)``."""
    return np.einsum("...ij,...j->...i", A, x)


def mean_transition(transition: str, A: np.ndarray, dt: float, substeps: int = 1) -> Callable:
    """The mean propagation ``(x, nu_hat) -> x_prior`` for ``transition``, resolved once (not per step):
    "kinematic" = Variant B (needs nu_hat), "cv" = Variant A (ignores it)."""
    if transition == "kinematic":
        def kinematic(x: np.ndarray, nu_hat: np.ndarray | None) -> np.ndarray:
            if nu_hat is None:
                raise ValueError("the kinematic transition needs nu_hat")
            return propagate_mean_kinematic(x, nu_hat, dt, substeps)

        return kinematic
    if transition == "cv":
        return lambda x, nu_hat: propagate_mean_cv(x, A)
    raise ValueError(f"transition must be one of {TRANSITIONS}, got {transition!r}")


def predict_covariance(P: np.ndarray, A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P = A P A^T + Q (MATH Eq. 40)."""
    return A @ P @ np.swapaxes(A, -1, -2) + Q


def predict(
    x: np.ndarray,
    P: np.ndarray,
    nu_hat: np.ndarray | None,
    A: np.ndarray,
    Q: np.ndarray,
    transition: str,
    dt: float,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """One KF prediction over dt: mean by ``transition`` ("kinematic" = Variant B, "cv" = Variant A),
    covariance P = A P A^T + Q (MATH Eq. 40). nu_hat is ignored (may be None) for "cv".

    Shapes: ``(..., 10), (..., 10, 10), (..., 5), (10, 10), (10, 10) or (..., 10, 10)
    -> (..., 10), (..., 10, 10)``.
    """
    return mean_transition(transition, A, dt, substeps)(x, nu_hat), predict_covariance(P, A, Q)


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    use: np.ndarray,
    R: np.ndarray,
    H: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masked KF update (MATH Eq. 41, 42, Joseph form 42b); rows with ``use`` False keep the prior.

    The posterior is computed for every row and then selected with ``np.where(use, posterior, prior)``, so
    unused rows come back bit-identical and their z is ignored (it may hold anything, NaN included).
    Measurement components 3, 4 must be theta, psi (true for H = I10, the default, and for H = [I5 0]):
    their innovation is wrapped to [-pi, pi). K is the gain, zeros where ``use`` is False.

    Shapes: ``(..., 10), (..., 10, 10), (..., m), (...), (m, m) or (..., m, m), (m, 10) or (..., m, 10)
    -> (..., 10), (..., 10, 10), (..., 10, m)``.
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    use = np.asarray(use, dtype=bool)
    if H is None:
        H = np.eye(DIM_X)
    HT = np.swapaxes(H, -1, -2)
    y = z - np.einsum("...ij,...j->...i", H, x)  # innovation, MATH Eq. 42
    y[..., ANGLES] = wrap_angle(y[..., ANGLES])
    PHT = P @ HT
    S = H @ PHT + R  # innovation covariance
    # K = P H^T S^-1 (MATH Eq. 41), as K^T = solve(S^T, (P H^T)^T)
    K = np.swapaxes(np.linalg.solve(np.swapaxes(S, -1, -2), np.swapaxes(PHT, -1, -2)), -1, -2)
    x_post = x + np.einsum("...ij,...j->...i", K, y)  # MATH Eq. 42
    I_KH = np.eye(DIM_X) - K @ H
    P_post = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)  # Joseph, MATH Eq. 42b
    x_out = np.where(use[..., None], x_post, x)
    P_out = np.where(use[..., None, None], P_post, P)
    K_out = np.where(use[..., None, None], K, 0.0)
    return x_out, P_out, K_out


def nu_from_state(x: np.ndarray) -> np.ndarray:
    """nu = J^-1(eta) eta_dot, held by Variant B (MATH §4.4). Shapes: ``(..., 10) -> (..., 5)``."""
    x = np.asarray(x, dtype=float)
    return ned_to_body(x[..., :5], x[..., 5:])

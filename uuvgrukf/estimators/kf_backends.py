"""Two interchangeable KF backends, one interface (DESIGN §5): ``batched`` (default), ``filterpy`` (oracle).

Both take and return arrays with leading batch axes ``(...)`` (episodes, followers): x ``(..., 10)``,
P ``(..., 10, 10)``, nu_hat ``(..., 5)``, z ``(..., 10)``, use ``(...)`` bool,
R ``(10, 10)`` or ``(..., 10, 10)``.
The measurement is the full state (H = I10, MATH Eq. 45); the yaw and pitch innovations are wrapped.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from uuvgrukf.kernels import kalman
from uuvgrukf.kernels.kinematics import wrap_angle
from uuvgrukf.state import ANGLES

BACKENDS = ("batched", "filterpy")


class KFBackend(Protocol):
    def predict(
        self, x: np.ndarray, P: np.ndarray, nu_hat: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def update(
        self, x: np.ndarray, P: np.ndarray, z: np.ndarray, use: np.ndarray, R: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


def _check_transition(transition: str) -> None:
    if transition not in kalman.TRANSITIONS:
        raise ValueError(f"transition must be one of {kalman.TRANSITIONS}, got {transition!r}")


class BatchedKF:
    """All rows at once with the masked numpy kernel (``uuvgrukf.kernels.kalman``)."""

    def __init__(self, A: np.ndarray, Q: np.ndarray, transition: str, dt: float, substeps: int = 1):
        _check_transition(transition)
        self.A, self.Q, self.transition, self.dt, self.substeps = A, Q, transition, dt, substeps
        self.H = np.eye(kalman.DIM_X)
        self._mean = kalman.mean_transition(transition, A, dt, substeps)  # resolved once, not per step

    def predict(self, x, P, nu_hat):
        return self._mean(x, nu_hat), kalman.predict_covariance(P, self.A, self.Q)

    def update(self, x, P, z, use, R):
        x, P, _ = kalman.update(x, P, z, use, R, self.H)
        return x, P


class FilterpyKF:
    """One ``filterpy.kalman.KalmanFilter(dim_x=10, dim_z=10)`` per row: the oracle for the batched backend.

    The filters are created on first use for the batch shape (``self.filters``, an object array of that shape)
    and kept; each call loads the row's x (as a (10, 1) column) and P into its filter, so the belief still
    lives in the caller's arrays. For the kinematic transition filterpy predicts the covariance and the mean
    is then overwritten with the Variant B mean from the kernel. z is always passed as a (10, 1) column
    (DESIGN §10a), with its angle components moved to Hx + wrap(z - Hx) so the innovation is wrapped as in
    the batched kernel. filterpy's update uses the Joseph form, as the kernel does.
    """

    def __init__(self, A: np.ndarray, Q: np.ndarray, transition: str, dt: float, substeps: int = 1):
        _check_transition(transition)
        self.A, self.Q, self.transition, self.dt, self.substeps = A, Q, transition, dt, substeps
        self.H = np.eye(kalman.DIM_X)
        self.filters: np.ndarray | None = None
        self._kinematic = transition == "kinematic"  # resolved once, not per step

    def _filters_for(self, batch_shape: tuple[int, ...]) -> np.ndarray:
        if self.filters is None or self.filters.shape != batch_shape:
            from filterpy.kalman import KalmanFilter  # lazy: filterpy pulls scipy

            filters = np.empty(batch_shape, dtype=object)
            for idx in np.ndindex(batch_shape):
                kf = KalmanFilter(dim_x=kalman.DIM_X, dim_z=kalman.DIM_X)
                kf.H = self.H.copy()
                filters[idx] = kf
            self.filters = filters
        return self.filters

    def _load(self, kf: Any, x_row: np.ndarray, P_row: np.ndarray) -> None:
        kf.x = np.array(x_row, dtype=float).reshape(kalman.DIM_X, 1)
        kf.P = np.array(P_row, dtype=float)

    def predict(self, x, P, nu_hat):
        x, P = np.asarray(x, dtype=float), np.asarray(P, dtype=float)
        batch = x.shape[:-1]
        filters = self._filters_for(batch)
        Q = np.broadcast_to(self.Q, batch + self.Q.shape[-2:])
        x_out, P_out = np.empty_like(x), np.empty_like(P)
        for idx in np.ndindex(batch):
            kf = filters[idx]
            self._load(kf, x[idx], P[idx])
            kf.predict(F=self.A, Q=Q[idx])
            if self._kinematic:
                x_row = kalman.propagate_mean_kinematic(x[idx], nu_hat[idx], self.dt, self.substeps)
                kf.x = x_row.reshape(kalman.DIM_X, 1)
            x_out[idx], P_out[idx] = kf.x[:, 0], kf.P
        return x_out, P_out

    def update(self, x, P, z, use, R):
        x, P, z = np.asarray(x, dtype=float), np.asarray(P, dtype=float), np.asarray(z, dtype=float)
        batch = x.shape[:-1]
        filters = self._filters_for(batch)
        use = np.broadcast_to(np.asarray(use, dtype=bool), batch)
        R = np.broadcast_to(R, batch + np.shape(R)[-2:])
        x_out, P_out = x.copy(), P.copy()
        for idx in np.ndindex(batch):
            if not use[idx]:
                continue
            kf = filters[idx]
            self._load(kf, x[idx], P[idx])
            Hx = self.H @ kf.x
            z_col = np.array(z[idx], dtype=float).reshape(kalman.DIM_X, 1)
            z_col[ANGLES, 0] = Hx[ANGLES, 0] + wrap_angle(z_col[ANGLES, 0] - Hx[ANGLES, 0])
            kf.update(z_col, R=np.array(R[idx]), H=self.H)
            if kf.x.shape != (kalman.DIM_X, 1):  # the silent shape trap of DESIGN §10a
                raise RuntimeError(f"filterpy state has shape {kf.x.shape}, expected (10, 1)")
            x_out[idx], P_out[idx] = kf.x[:, 0], kf.P
        return x_out, P_out


def make_backend(name: str, **kw: Any) -> BatchedKF | FilterpyKF:
    """Build a KF backend by name: "batched" (default) or "filterpy"; ``kw`` go to its constructor."""
    if name == "batched":
        return BatchedKF(**kw)
    if name == "filterpy":
        return FilterpyKF(**kw)
    raise ValueError(f"KF backend must be one of {BACKENDS}, got {name!r}")

"""Metrics (DESIGN §9): pure functions on recorded arrays, shared by evaluate, report and tests.

Errors are e = actual - desired with the desired state built from the TRUE leader, angles wrapped.
Shapes: errors ``(..., T, Q)`` with time on the second-to-last axis; results ``(..., Q)``.
"""

from __future__ import annotations

import math

import numpy as np

from uuvgrukf.kernels.kinematics import wrap_angle
from uuvgrukf.state import ANGLES, STATE, expand_groups

QUANTITIES = STATE
METRICS = ("settle_time_s", "max_abs_after", "rmse", "jitter_max", "jitter_rms")
FOLLOWER_METRICS = ("min_separation_m", "min_depth_m", "realised_loss_rate", "saturated_fraction")


def errors(eta: np.ndarray, eta_dot: np.ndarray, eta_d: np.ndarray, eta_dot_d: np.ndarray) -> np.ndarray:
    """e = [eta - eta_d (angles wrapped); eta_dot - eta_dot_d], ``(..., 10)``."""
    e = np.concatenate([eta - eta_d, eta_dot - eta_dot_d], -1)
    e[..., ANGLES] = wrap_angle(e[..., ANGLES])
    return e


def settle_time(e: np.ndarray, t: np.ndarray, band: np.ndarray) -> np.ndarray:
    """First time after which |e| stays <= band to the end; 0 if always inside, NaN if outside at the end."""
    outside = np.abs(e) > band  # (..., T, Q)
    T = t.shape[0]
    rev = outside[..., ::-1, :]
    any_out = outside.any(-2)
    last_out = T - 1 - np.argmax(rev, axis=-2)  # index of the last sample outside the band
    idx = np.where(any_out, last_out + 1, 0)
    out = np.where(idx < T, t[np.minimum(idx, T - 1)], np.nan)
    return np.where(any_out, out, 0.0)


def _after(e: np.ndarray, t: np.ndarray, t0: float) -> np.ndarray:
    return e[..., t >= t0 - 1e-9, :]


def max_abs_after(e: np.ndarray, t: np.ndarray, t0: float) -> np.ndarray:
    return np.abs(_after(e, t, t0)).max(-2)


def rmse(e: np.ndarray, t: np.ndarray, t0: float) -> np.ndarray:
    return np.sqrt(np.mean(_after(e, t, t0) ** 2, axis=-2))


def jitter(e: np.ndarray, t: np.ndarray, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """(max, RMS) of the first difference e[k] - e[k-1] over t >= t0."""
    d = np.diff(_after(e, t, t0), axis=-2)
    return np.abs(d).max(-2), np.sqrt(np.mean(d**2, axis=-2))


def bands(position: float, angle: float, speed: float, rate: float) -> np.ndarray:
    return expand_groups([position, angle, speed, rate])


def follower_metrics(e: np.ndarray, t: np.ndarray, band: np.ndarray, t0: float) -> dict[str, np.ndarray]:
    """All quantity metrics for errors ``(..., T, 10)`` -> dict of ``(..., 10)``."""
    jmax, jrms = jitter(e, t, t0)
    return {
        "settle_time_s": settle_time(e, t, band),
        "max_abs_after": max_abs_after(e, t, t0),
        "rmse": rmse(e, t, t0),
        "jitter_max": jmax,
        "jitter_rms": jrms,
    }


def min_separation(positions: np.ndarray) -> np.ndarray:
    """Closest approach of each vehicle to any other over the whole run, ``(B, T, N, 3) -> (B, N)``."""
    N = positions.shape[-2]
    d = np.linalg.norm(positions[..., :, None, :] - positions[..., None, :, :], axis=-1)  # (B, T, N, N)
    d[..., np.arange(N), np.arange(N)] = np.inf
    return d.min(-1).min(-2)


def min_depth(positions: np.ndarray) -> np.ndarray:
    """Shallowest depth of each vehicle over the whole run (z down; < 0: it broke the surface),
    ``(B, T, N, 3) -> (B, N)``."""
    return positions[..., 2].min(-2)


def saturated_fraction(saturated: np.ndarray) -> np.ndarray:
    """Fraction of the control periods in which an actuator limit cut tau (plant=hydro), ``(B, T, N) -> (B, N)``."""
    return saturated.mean(-2)


def interval95(values: np.ndarray) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values: Student-t 95 % confidence interval of the mean."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(v.mean())
    if n == 1:
        return mean, mean, mean, 1
    half = t975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return mean, mean - half, mean + half, n


def t975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` degrees of freedom: scipy's ``stdtrit``, the function that
    ``scipy.stats.t.ppf`` evaluates (the same number), imported lazily from scipy.special (about 0.2 s) rather
    than scipy.stats (about 1 s)."""
    from scipy.special import stdtrit

    return float(stdtrit(dof, 0.975))

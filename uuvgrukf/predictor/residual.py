"""The second predictor design (issue: estimators for a manoeuvring leader): a GRU that predicts what the
kinematic model misses, directly at several horizons, from a flagged history (numpy only).

- **History** (``predictor.history=flagged``): the last L = W + 1 broadcast slots up to the *anchor*, the last
  received packet. A lost slot holds a kinematic fill (Variant B from the previous slot, MATH §4.4) and a flag
  0, a received one the packet and a flag 1; fused estimates never enter it. Inputs: the W increments of
  :mod:`uuvgrukf.predictor.features` (heading frame of the anchor) with the flag of each pair's later slot,
  ``(W, 11)``.
- **Target** (``predictor.target=residual``): for each horizon h_j in ``predictor.horizons_s`` (multiples
  1, 2, ... of the sample period), the residual of the truth with respect to the kinematic prediction from the
  anchor, ``rho_j = frame(X(t_a + h_j) - K(X_a, h_j))``, expressed in the anchor's heading frame (positions and
  horizontal velocities rotated by R_z(psi_a)^T, angles wrapped). K is the KF's own mean prediction, so a
  residual of zero is the kf's estimate exactly.
- **Training**: every anchor of every episode with random loss masks on the slots before it (Bernoulli with a
  rate uniform in ``train.loss_rate_range``), so the network sees fills where the link dropped packets.

Shapes: episodes ``(M, 10)`` at the sample period; windows ``(n, L, 10)``; flags ``(n, L)``; residuals
``(n, H, 10)``.
"""

from __future__ import annotations

import numpy as np

from uuvgrukf.config import Features
from uuvgrukf.kernels.kalman import nu_from_state, propagate_mean_kinematic
from uuvgrukf.kernels.kinematics import rot_z, wrap_angle
from uuvgrukf.predictor.features import encode, packet_noise
from uuvgrukf.state import ANGLES, N_STATE

N_IN = N_STATE + 1  # increments and the received flag


def kinematic(x: np.ndarray, horizon_s: float, dt: float) -> np.ndarray:
    """K(x, h): Variant B's mean after ``horizon_s`` with nu held, in steps of the control period ``dt``
    (the KF's own prediction). Shapes: ``(..., 10) -> (..., 10)``."""
    steps = max(1, round(horizon_s / dt))
    return propagate_mean_kinematic(x, nu_from_state(x), horizon_s, steps)


def to_frame(d: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """A state difference ``(..., 10)`` in the heading frame of ``psi`` ``(...)`` (angles wrapped)."""
    out = np.array(d, dtype=float, copy=True)
    R = rot_z(psi)
    out[..., 0:2] = np.einsum("...ji,...j->...i", R, d[..., 0:2])
    out[..., 5:7] = np.einsum("...ji,...j->...i", R, d[..., 5:7])
    out[..., ANGLES] = wrap_angle(d[..., ANGLES])
    return out


def from_frame(r: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """The inverse of :func:`to_frame` (without unwrapping): world-frame difference ``(..., 10)``."""
    out = np.array(r, dtype=float, copy=True)
    R = rot_z(psi)
    out[..., 0:2] = np.einsum("...ij,...j->...i", R, r[..., 0:2])
    out[..., 5:7] = np.einsum("...ij,...j->...i", R, r[..., 5:7])
    return out


def fill(window: np.ndarray, flags: np.ndarray, period_s: float, dt: float) -> np.ndarray:
    """Replace the lost slots (flag 0) by kinematic fills from the slot before, in order (the first slot is
    always kept). Shapes: ``(n, L, 10), (n, L) -> (n, L, 10)``."""
    out = np.array(window, dtype=float, copy=True)
    for j in range(1, out.shape[1]):
        lost = ~flags[:, j]
        if lost.any():
            out[lost, j] = kinematic(out[lost, j - 1], period_s, dt)
    return out


def inputs(window: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """Raw network inputs of filled windows: increments and the later slot's flag, ``(n, W, 11)``."""
    inc = encode(Features.increment, window)
    return np.concatenate([inc, flags[:, 1:, None].astype(float)], -1)


def residual_targets(anchor: np.ndarray, futures: np.ndarray, horizons_s: list[float], dt: float,
                     frame_psi: np.ndarray | None = None) -> np.ndarray:
    """rho_j for the anchors ``(n, 10)`` and the true future states ``(n, H, 10)``: ``(n, H, 10)``, in the
    heading frame of ``frame_psi`` ``(n,)`` (default: the anchor's own heading)."""
    preds = np.stack([kinematic(anchor, h, dt) for h in horizons_s], 1)
    psi = anchor[:, 4] if frame_psi is None else frame_psi
    return to_frame(futures - preds, psi[:, None])


def training_windows(
    episodes: list[np.ndarray], window: int, horizons_s: list[float], period_s: float, dt: float,
    loss_range: list[float], rng: np.random.Generator, noise: list[float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every anchor of every episode with a random loss mask before it.

    ``noise`` (``train.input_noise``): every slot's packet carries positioning noise as the link adds it
    (:func:`uuvgrukf.predictor.features.packet_noise`, drawn after the masks), and the fills start from the noisy
    packets. The target stays the residual of the truth against the kinematic prediction from the TRUE anchor,
    in the noisy anchor's heading frame (the frame the online estimator rotates back with): the kf's estimate the
    correction is added to is its own filtered anchor, not the raw packet, so what the GRU must supply is what the
    kinematic model misses, not the packet's noise.

    Returns raw ``inputs (n, W, 11)``, ``targets (n, H, 10)``, the filled ``windows (n, L, 10)`` and the true
    ``futures (n, H, 10)``; an episode with M samples gives max(M - L - n_h + 1, 0) anchors (n_h the longest
    horizon in samples).
    """
    L = window + 1
    steps = [round(h / period_s) for h in horizons_s]
    wins, futs = [], []
    for states in episodes:
        states = np.asarray(states, dtype=float)
        n = len(states) - L - max(steps) + 1
        if n <= 0:
            continue
        idx = np.arange(n)[:, None] + np.arange(L)[None, :]
        wins.append(states[idx])
        futs.append(np.stack([states[np.arange(n) + L - 1 + s] for s in steps], 1))
    if not wins:
        return (np.empty((0, window, N_IN)), np.empty((0, len(steps), N_STATE)), np.empty((0, L, N_STATE)),
                np.empty((0, len(steps), N_STATE)))
    win, fut = np.concatenate(wins), np.concatenate(futs)
    rate = rng.uniform(loss_range[0], loss_range[1], size=(len(win), 1))
    flags = rng.random((len(win), L)) >= rate
    flags[:, -1] = True  # the anchor is the last received packet
    flags[:, 0] = True  # fills start from a known slot
    if noise is None:
        filled = fill(win, flags, period_s, dt)
        return inputs(filled, flags), residual_targets(filled[:, -1], fut, horizons_s, dt), filled, fut
    filled = fill(win + packet_noise(win.shape, noise, rng), flags, period_s, dt)
    targets = residual_targets(win[:, -1], fut, horizons_s, dt, frame_psi=filled[:, -1, 4])
    return inputs(filled, flags), targets, filled, fut

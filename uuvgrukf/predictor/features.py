"""GRU features (MATH §6): the one encoding shared by training and the online estimator (numpy only).

A state is X = [x, y, z, theta, psi, x_dot, y_dot, z_dot, theta_dot, psi_dot] (psi unwrapped). A *history* is
the last ``history_length(features, W)`` samples at the predictor's spacing; it encodes to W input vectors.

- ``absolute`` (the paper's reading): the inputs are the W states themselves, the target is the next state.
- ``increment`` (the project default): for each consecutive pair (a, b) of the W + 1 samples,
  ``[R_z(psi_last)^T (p_b - p_a)_xy, dz, dtheta, wrap(dpsi), R_z(psi_last)^T [x_dot_b, y_dot_b], z_dot_b,
  theta_dot_b, psi_dot_b]`` with psi_last the yaw of the history's LAST sample; the target is the same vector
  for the pair (last, next). Invariant to translation and to rotation about the vertical axis; a reflection about
  the heading axis (left turn <-> right turn) multiplies inputs and target by ``MIRROR``.

Both kinds keep the state's index layout (0-2 positions, 3-4 angles, 5-7 speeds, 8-9 rates), so the std
floors and R_gru apply per index. Shapes: any leading batch axes ``(...)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.config import Features
from uuvgrukf.kernels.kinematics import rot_z, wrap_angle
from uuvgrukf.state import N_STATE, expand_groups
from uuvgrukf.timegrid import steps_per

# z-score std floors per index (MATH §6): 0.01 m, 1e-3 rad, 1e-3 m/s, 1e-4 rad/s
INCREMENT_STD_FLOOR = np.array([1e-2] * 3 + [1e-3] * 2 + [1e-3] * 3 + [1e-4] * 2)
ABSOLUTE_STD_FLOOR = np.full(N_STATE, 1e-8)
# Reflection about the heading axis (a left turn is a mirrored right turn) acts on an increment vector by
# negating its lateral components: dy in the heading frame, dpsi, the lateral velocity and psi_dot.
MIRROR = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0])


def history_length(features: Features, window: int) -> int:
    """Absolute samples a window needs: W (absolute) or W + 1 (increment: W increments)."""
    return window + 1 if features is Features.increment else window


def resample(t: np.ndarray, states: np.ndarray, period_s: float) -> np.ndarray:
    """The samples of a uniformly sampled record at t = m * period_s. Shapes: ``(T,), (T, 10) -> (M, 10)``.

    Works on integer step numbers k = round(t / dt), so accumulated float error in ``t`` cannot drop or
    duplicate a sample. Raises ``ValueError`` if the record is not uniform or period_s is not a multiple
    of its step dt.
    """
    t, states = np.asarray(t, dtype=float), np.asarray(states, dtype=float)
    if len(t) < 2:
        return states[np.isclose(t / period_s, np.rint(t / period_s), rtol=0.0, atol=1e-9)]
    dt = float(np.median(np.diff(t)))
    k = np.rint(t / dt).astype(np.int64)
    if dt <= 0 or np.any(np.diff(k) != 1) or not np.allclose(k * dt, t, rtol=0.0, atol=1e-6 * dt):
        raise ValueError("the record's time stamps are not uniformly spaced")
    step = steps_per(period_s, dt, "the sample period")
    return states[k % step == 0]


def _to_heading(v: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """R_z(psi)^T v for horizontal vectors ``(..., 2)`` with psi ``(...)``."""
    return np.einsum("...ji,...j->...i", rot_z(psi), v)


def _from_heading(v: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """R_z(psi) v, the inverse of :func:`_to_heading`."""
    return np.einsum("...ij,...j->...i", rot_z(psi), v)


def _pair_increments(a: np.ndarray, b: np.ndarray, psi_last: np.ndarray) -> np.ndarray:
    """Increments of the pairs (a, b) in the heading frame of psi_last. ``(..., 10), (...) -> (..., 10)``."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0:2] = _to_heading(b[..., 0:2] - a[..., 0:2], psi_last)
    out[..., 2:4] = b[..., 2:4] - a[..., 2:4]  # dz, dtheta
    out[..., 4] = wrap_angle(b[..., 4] - a[..., 4])
    out[..., 5:7] = _to_heading(b[..., 5:7], psi_last)
    out[..., 7:10] = b[..., 7:10]  # z_dot, theta_dot, psi_dot
    return out


def encode(features: Features, history: np.ndarray) -> np.ndarray:
    """Raw (un-normalised) inputs of a history. Shapes: ``(..., L, 10) -> (..., W, 10)``."""
    history = np.asarray(history, dtype=float)
    if features is Features.absolute:
        return history.copy()
    psi_last = history[..., -1:, 4]  # (..., 1): broadcast over the W pairs
    return _pair_increments(history[..., :-1, :], history[..., 1:, :], psi_last)


def target(features: Features, history: np.ndarray, next_state: np.ndarray) -> np.ndarray:
    """Raw target for the sample after a history. Shapes: ``(..., L, 10), (..., 10) -> (..., 10)``."""
    next_state = np.asarray(next_state, dtype=float)
    if features is Features.absolute:
        return next_state.copy()
    last = np.asarray(history, dtype=float)[..., -1, :]
    return _pair_increments(last, next_state, last[..., 4])


def decode(features: Features, history: np.ndarray, output: np.ndarray) -> np.ndarray:
    """Absolute next state from a raw (de-normalised) output; exact inverse of :func:`target`.

    Shapes: ``(..., L, 10), (..., 10) -> (..., 10)``. Yaw stays unwrapped: psi_next = psi_last + dpsi.
    """
    output = np.asarray(output, dtype=float)
    if features is Features.absolute:
        return output.copy()
    last = np.asarray(history, dtype=float)[..., -1, :]
    psi = last[..., 4]
    out = np.empty(np.broadcast_shapes(last.shape, output.shape))
    out[..., 0:2] = last[..., 0:2] + _from_heading(output[..., 0:2], psi)
    out[..., 2:5] = last[..., 2:5] + output[..., 2:5]  # z, theta, psi
    out[..., 5:7] = _from_heading(output[..., 5:7], psi)
    out[..., 7:10] = output[..., 7:10]
    return out


@dataclass(frozen=True, eq=False)
class Normaliser:
    """Per-feature z-score of inputs and targets, fitted on the training windows. Arrays ``(10,)``."""

    in_mean: np.ndarray
    in_std: np.ndarray
    out_mean: np.ndarray
    out_std: np.ndarray

    @classmethod
    def fit(cls, features: Features, inputs: np.ndarray, targets: np.ndarray) -> Normaliser:
        """Fit on raw ``inputs (n, W, 10)`` and ``targets (n, 10)``; std floored per MATH §6."""
        floor = INCREMENT_STD_FLOOR if features is Features.increment else ABSOLUTE_STD_FLOOR
        x = np.asarray(inputs, dtype=float).reshape(-1, N_STATE)
        y = np.asarray(targets, dtype=float).reshape(-1, N_STATE)
        return cls(x.mean(0), np.maximum(x.std(0), floor), y.mean(0), np.maximum(y.std(0), floor))

    def inputs(self, x: np.ndarray) -> np.ndarray:
        return (x - self.in_mean) / self.in_std

    def targets(self, y: np.ndarray) -> np.ndarray:
        return (y - self.out_mean) / self.out_std

    def outputs(self, y_norm: np.ndarray) -> np.ndarray:
        """De-normalise a model output back to a raw target."""
        return np.asarray(y_norm, dtype=float) * self.out_std + self.out_mean

    def to_dict(self) -> dict[str, list[float]]:
        return {k: [float(v) for v in getattr(self, k)] for k in ("in_mean", "in_std", "out_mean", "out_std")}

    @classmethod
    def from_dict(cls, d: dict) -> Normaliser:
        return cls(**{k: np.asarray(d[k], dtype=float) for k in ("in_mean", "in_std", "out_mean", "out_std")})


def packet_noise(shape: tuple[int, ...], std: list[float] | None, rng: np.random.Generator) -> np.ndarray:
    """Positioning noise as the link adds it to a broadcast (``channel.noise``): independent normal draws with
    the std of each state group, ``std`` = [position m, angle rad, speed m/s, rate rad/s], for states of
    ``shape`` ``(..., 10)``; zeros (and no draws) when ``std`` is None (``train.input_noise``)."""
    if std is None:
        return np.zeros(shape)
    return rng.normal(size=shape) * expand_groups(std)


def noisy_windows(features: Features, histories: np.ndarray, nexts: np.ndarray, std: list[float] | None,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`make_windows`' four arrays for histories whose packets carry noise (``train.input_noise``): the
    inputs encode the noisy history, the target is the TRUE next state seen from the noisy history (what the
    online estimator must predict from the packets it receives)."""
    noisy = histories + packet_noise(histories.shape, std, rng)
    return encode(features, noisy), target(features, noisy, nexts), noisy, nexts


def make_windows(
    episodes: list[np.ndarray], features: Features, window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sequence-to-one windows over each resampled episode ``(M_e, 10)``, never across episodes.

    Returns raw ``inputs (n, W, 10)``, raw ``targets (n, 10)``, the absolute ``histories (n, L, 10)`` and
    ``nexts (n, 10)``; an episode with M_e samples gives max(M_e - L, 0) windows.
    """
    length = history_length(features, window)
    hist, nxt = [], []
    for states in episodes:
        states = np.asarray(states, dtype=float)
        n = len(states) - length
        if n <= 0:
            continue
        idx = np.arange(n)[:, None] + np.arange(length)[None, :]
        hist.append(states[idx])
        nxt.append(states[length:])
    histories = np.concatenate(hist) if hist else np.empty((0, length, N_STATE))
    nexts = np.concatenate(nxt) if nxt else np.empty((0, N_STATE))
    return encode(features, histories), target(features, histories, nexts), histories, nexts

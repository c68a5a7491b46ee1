"""Metrics of the leader estimate and the steady/manoeuvring split (DESIGN §9, issue 10): pure numpy functions.

Per follower, over the steps with t >= ``metrics.t0_s`` (T_b = ``channel.broadcast_period_s``):

- **estimate error** d_k = ||hat[k, :3] - eta_leader[k, :3]||: the 3-D distance between the leader position the
  follower used at step k and the true one. ``estimate_rmse_m`` = sqrt(mean d²), ``estimate_max_m`` = max d.
- **error before a packet**: d at step k - 1 for every step k >= 1 at which a broadcast reached the follower, i.e.
  the estimate just before a packet corrects it (the worst moment of each estimator);
  ``estimate_before_packet_mean_m``, ``estimate_before_packet_max_m``. NaN when no packet arrived.
- **phases**: the plan's commanded yaw rate or dive rate *changes* at step j when it differs from step j - 1 (the
  unsmoothed commands; the smoothed plan starts turning half a switch ramp earlier). Step k is **manoeuvring** for a
  follower when a change happened at some j <= k that is either recent (t_k - t_j < T_b) or newer than the
  follower's last received packet (j > m, t_m the latest step <= k whose broadcast reached it; t = 0 counts): a
  change the follower has not yet seen in a packet, however long the outage. Else **steady**. Without loss the
  second condition adds nothing (the next packet comes within T_b), so the phases are then the plan's alone;
  under loss they are per follower. In each phase
  ``position_rmse_<phase>_m`` = sqrt(mean ||e_xyz||²) and ``position_max_<phase>_m`` = max over the phase's steps
  and x, y, z of |e| (the definitions of the comparison's position RMSE and max position error, restricted to the
  phase), ``estimate_rmse_<phase>_m`` and ``estimate_max_<phase>_m`` likewise for d. NaN when the phase has no
  step after t0 (a spiral never manoeuvres).
- **packet age** a_k = t_k - t_m, t_m the stamp of the newest packet the follower has fused by step k (with no
  delay, the latest step <= k whose broadcast reached it); t = 0 counts as a packet (every estimator starts from
  the true leader state, DESIGN §5). With no delay a received step has age 0; one lost
  packet brings the age to [4, 8) s. Per age bin ``estimate_rmse_age_<bin>_m`` (NaN when empty) and
  ``estimate_steps_age_<bin>`` (the step count), so that the RMSE pooled over episodes and followers is
  sqrt(sum n rmse² / sum n) (:func:`pooled_rmse`).
- **age of information** (MATH §12.5): Delta(t) = t - t_m grows at rate 1 between packets and drops at each
  fused one (at its arrival, to the packet's delay), so on the control grid Delta(t_k) is the packet age a_k, and
  on [t_k, t_k+1) it is a_k + (t - t_k). ``aoi_mean_s`` is its exact time average over the steps after t0,
  mean(a_k) + dt/2; ``aoi_peak_s`` the mean over the fusing steps k >= 1 after t0 of the value just before the
  update, t_k - t_(previous stamp). NaN when no packet arrived after t0. The streamed metrics
  (:mod:`uuvgrukf.analysis.stream`) take the fusing steps and stamps from the loop; the post-hoc
  :func:`estimate_metrics` takes a ``received`` mask of fusing steps and so assumes no delay (stamp = step).

Shapes: time on the last axis; ``(..., T)`` in, ``(...)`` out.
"""

from __future__ import annotations

import math

import numpy as np

PHASES = ("steady", "manoeuvre")
AGE_BINS = (("0_4", 0.0, 4.0), ("4_8", 4.0, 8.0), ("8_12", 8.0, 12.0), ("12_20", 12.0, 20.0),
            ("20_up", 20.0, math.inf))  # (name, low, high) [s]: low <= age < high
# age of information (Kaul, Yates & Gruteser 2012; MATH §12.5): the time average of Delta(t) = t - stamp of the
# newest packet held, and the mean of its peaks (the value just before each update)
AOI_METRICS = ("aoi_mean_s", "aoi_peak_s")
ESTIMATE_METRICS = (
    "estimate_rmse_m", "estimate_max_m", "estimate_before_packet_mean_m", "estimate_before_packet_max_m",
    *(f"{what}_{stat}_{phase}_m" for what in ("position", "estimate") for stat in ("rmse", "max")
      for phase in PHASES),
    *AOI_METRICS,
)
AGE_RMSE = tuple(f"estimate_rmse_age_{name}_m" for name, _, _ in AGE_BINS)
AGE_STEPS = tuple(f"estimate_steps_age_{name}" for name, _, _ in AGE_BINS)
AGE_METRICS = AGE_RMSE + AGE_STEPS
TOL = 1e-9  # [s]: times are k dt, so a difference of them may be off by an ulp


def age_label(name: str) -> str:
    """``"4_8"`` -> ``"4–8 s"``, ``"20_up"`` -> ``"> 20 s"``."""
    lo, hi = name.split("_")
    return f"> {lo} s" if hi == "up" else f"{lo}–{hi} s"


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance over the last axis, ``(..., 3), (..., 3) -> (...)``."""
    return np.linalg.norm(a - b, axis=-1)


def changes(yaw_cmd: np.ndarray, dive_cmd: np.ndarray) -> np.ndarray:
    """True at the steps where a commanded rate differs from the step before (never at k = 0), ``(..., T)``."""
    out = np.zeros(np.broadcast_shapes(yaw_cmd.shape, dive_cmd.shape), dtype=bool)
    out[..., 1:] = (np.diff(yaw_cmd, axis=-1) != 0) | (np.diff(dive_cmd, axis=-1) != 0)
    return out


def last_change(change: np.ndarray) -> np.ndarray:
    """The latest step j <= k with ``change`` True (-1: none yet), ``(..., T) -> (..., T)`` int64."""
    k = np.arange(change.shape[-1])
    return np.maximum.accumulate(np.where(change, k, -1), axis=-1).astype(np.int64)


def last_received(received: np.ndarray) -> np.ndarray:
    """The latest step m <= k whose broadcast reached the follower (t = 0 counts as one), ``(..., T)`` int64."""
    k = np.arange(received.shape[-1])
    return np.maximum.accumulate(np.where(received, k, 0), axis=-1).astype(np.int64)


def is_manoeuvring(k, last_change_k, last_rx_k, period_steps: int):
    """The phase rule at step k from the latest change and the latest received packet: a change within the
    last ``period_steps`` or newer than the packet. Both backends apply exactly this comparison."""
    return (last_change_k >= 0) & (last_change_k > np.minimum(k - period_steps, last_rx_k))


def manoeuvring(change: np.ndarray, period_steps: int, received: np.ndarray | None = None) -> np.ndarray:
    """True at step k when ``change`` is True at some j <= k with k - period_steps < j, or (given ``received``,
    broadcastable against ``change``) with j newer than the last received packet, ``(..., T)``."""
    lc = last_change(change)
    k = np.arange(change.shape[-1])
    if received is None:
        return is_manoeuvring(k, lc, np.full_like(lc, np.iinfo(np.int64).max), period_steps)
    return is_manoeuvring(k, lc, last_received(received), period_steps)


def packet_age(t: np.ndarray, received: np.ndarray) -> np.ndarray:
    """Time since the last received packet (t = 0 counts as one), ``(T,), (..., T) -> (..., T)`` [s]."""
    return t - t[last_received(received)]


def masked_rmse(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    n = mask.sum(-1)
    return np.where(n > 0, np.sqrt(np.where(mask, x**2, 0.0).sum(-1) / np.maximum(n, 1)), np.nan)


def masked_mean(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    n = mask.sum(-1)
    return np.where(n > 0, np.where(mask, x, 0.0).sum(-1) / np.maximum(n, 1), np.nan)


def masked_max(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Max of non-negative ``x`` where ``mask`` (NaN where nothing is masked in)."""
    return np.where(mask.any(-1), np.where(mask, x, -np.inf).max(-1), np.nan)


def before_packet(received: np.ndarray) -> np.ndarray:
    """True at step k - 1 for every received step k >= 1, ``(..., T)``."""
    out = np.zeros_like(received, dtype=bool)
    out[..., :-1] = received[..., 1:]
    return out


def age_bins(age: np.ndarray) -> np.ndarray:
    """Index of each age's bin in :data:`AGE_BINS`, ``(...) -> (...)`` int."""
    edges = np.array([lo for _, lo, _ in AGE_BINS])
    return np.searchsorted(edges, age + TOL, side="right") - 1


def estimate_metrics(t: np.ndarray, t0: float, e_pos: np.ndarray, d: np.ndarray, received: np.ndarray,
                     manoeuvre: np.ndarray) -> dict[str, np.ndarray]:
    """Every metric of the module docstring: ``e_pos (..., T, 3)`` the follower's position error, ``d (..., T)``
    its estimate error, ``received (..., T)`` its packets, ``manoeuvre`` (broadcastable to ``(..., T)``) the
    phase; returns :data:`ESTIMATE_METRICS` and :data:`AGE_METRICS`, each ``(...)``."""
    after = np.broadcast_to(t >= t0 - TOL, d.shape)
    manoeuvre = np.broadcast_to(manoeuvre, d.shape)
    pos, pos_abs = np.linalg.norm(e_pos, axis=-1), np.abs(e_pos).max(-1)
    before = before_packet(received) & after
    out = {
        "estimate_rmse_m": masked_rmse(d, after), "estimate_max_m": masked_max(d, after),
        "estimate_before_packet_mean_m": masked_mean(d, before), "estimate_before_packet_max_m": masked_max(d, before),
    }
    for phase, in_phase in zip(PHASES, (~manoeuvre & after, manoeuvre & after), strict=True):
        out[f"position_rmse_{phase}_m"] = masked_rmse(pos, in_phase)
        out[f"position_max_{phase}_m"] = masked_max(pos_abs, in_phase)
        out[f"estimate_rmse_{phase}_m"] = masked_rmse(d, in_phase)
        out[f"estimate_max_{phase}_m"] = masked_max(d, in_phase)
    age = packet_age(t, received)
    which = age_bins(age)
    for i, (rmse_name, steps_name) in enumerate(zip(AGE_RMSE, AGE_STEPS, strict=True)):
        in_bin = after & (which == i)
        out[rmse_name], out[steps_name] = masked_rmse(d, in_bin), in_bin.sum(-1)
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 0.0
    out["aoi_mean_s"] = masked_mean(np.broadcast_to(age, d.shape), after) + dt / 2
    peak = np.zeros(d.shape)
    peak[..., 1:] = np.broadcast_to(age, d.shape)[..., :-1] + (t[1:] - t[:-1])  # just before step k's update
    peaks = np.broadcast_to(received, d.shape) & after
    peaks[..., 0] = False
    out["aoi_peak_s"] = masked_mean(peak, peaks)
    return {k: out[k] for k in ESTIMATE_METRICS + AGE_METRICS}


def pooled_rmse(rmse: np.ndarray, steps: np.ndarray) -> tuple[float, int]:
    """(RMSE over all the steps of several groups, total steps) from each group's RMSE and step count."""
    rmse, steps = np.asarray(rmse, float), np.asarray(steps, float)
    use = steps > 0
    n = int(steps[use].sum())
    return (math.sqrt(float((steps[use] * rmse[use] ** 2).sum()) / n) if n else math.nan), n

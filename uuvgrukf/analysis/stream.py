"""Streaming metrics (issue 13): every evaluate metric accumulated step by step as the rollout runs.

The metrics of :mod:`uuvgrukf.analysis.metrics` and :mod:`uuvgrukf.analysis.estimate` are defined on whole
records; here the same definitions are folded into running sums, maxima and last-seen indices, so that memory no
longer grows with duration x episodes. The layout (:data:`FIELDS`) is shared by both backends: the numpy
rollout calls :func:`update` (vectorised over rows), the numba kernel (:mod:`uuvgrukf.sim.fast`) updates the same
arrays row by row in the same order, and :func:`finalise` turns either into metric arrays. Both accumulate over
time sequentially, so the two backends sum in the same order; against the post-hoc functions (pairwise sums)
they agree to rounding (tests).

Per step k (t_k = k dt, "after" = t_k >= t0 - 1e-9, a suffix of the run), per follower and quantity q of
e = actual - desired (desired from the TRUE leader):

- settling: ``last_out`` = the last k with |e_q| > band_q (-1: never) -> t[last_out + 1], NaN if that is the end;
- max |e_q| and sum e_q² over the after steps; jitter from d_k = e_k - e_{k-1} over consecutive after steps;
- the leader-estimate distance d_k: sum d², max d after t0; d_{k-1} at every received step k >= 1 whose
  k - 1 is after t0 (the error just before a packet); per phase (steady / manoeuvring, from the plan's
  commands and the follower's last received packet, ``estimate.is_manoeuvring``) sum and max of the position
  error and of d; per packet-age bin sum d² and the step count;
- per vehicle: the closest approach to any other vehicle, the shallowest depth reached (z down: a negative value
  means the vehicle broke the surface), the number of saturated control periods.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.analysis import estimate
from uuvgrukf.analysis import metrics as M
from uuvgrukf.analysis.estimate import AGE_BINS, AGE_RMSE, AGE_STEPS, PHASES, TOL
from uuvgrukf.config import Config
from uuvgrukf.kernels.channel import realised_loss_rate
from uuvgrukf.state import ANGLES

AGE_EDGES = np.array([lo for _, lo, _ in AGE_BINS])
N_AGE, N_PHASE = len(AGE_BINS), len(PHASES)

# name -> (trailing shape kind, dtype, initial value); "q": (B, F, 10), "f": (B, F), "p": (B, F, phases),
# "a": (B, F, age bins), "v": (B, N). The numba kernel takes them in this order.
FIELDS: dict[str, tuple[str, type, float]] = {
    "last_out": ("q", np.int64, -1), "max_after": ("q", np.float64, 0.0), "sumsq": ("q", np.float64, 0.0),
    "jit_max": ("q", np.float64, 0.0), "jit_sumsq": ("q", np.float64, 0.0), "prev_e": ("q", np.float64, 0.0),
    "d_sumsq": ("f", np.float64, 0.0), "d_max": ("f", np.float64, 0.0), "bp_sum": ("f", np.float64, 0.0),
    "bp_max": ("f", np.float64, 0.0), "bp_n": ("f", np.int64, 0), "prev_d": ("f", np.float64, 0.0),
    "last_rx": ("f", np.int64, 0),
    "ph_pos_sumsq": ("p", np.float64, 0.0), "ph_pos_max": ("p", np.float64, 0.0),
    "ph_est_sumsq": ("p", np.float64, 0.0), "ph_est_max": ("p", np.float64, 0.0), "ph_n": ("p", np.int64, 0),
    "age_sumsq": ("a", np.float64, 0.0), "age_n": ("a", np.int64, 0),
    "min_sep": ("v", np.float64, np.inf), "sat_n": ("v", np.int64, 0), "min_z": ("v", np.float64, np.inf),
    "aoi_sum": ("f", np.float64, 0.0), "aoi_peak_sum": ("f", np.float64, 0.0), "aoi_peak_n": ("f", np.int64, 0),
}


@dataclass(frozen=True)
class StreamSpec:
    """What the accumulators need besides the states, built once per rollout."""

    t0_s: float  # metrics.t0_s
    band: np.ndarray  # (B, 10) settling band per row (ideal rows: the ideal bands)
    last_change: np.ndarray  # (P, T) int64: the latest step <= k where a plan row's command changed (-1: none)
    period: int  # broadcast period in steps (the phase rule's recent-change window)
    plan_rows: np.ndarray  # (B,) plan row of batch row b



def after_mask(T: int, dt: float, t0_s: float) -> np.ndarray:
    """``t >= t0 - 1e-9`` on the control grid, as the post-hoc metrics define it, ``(T,)``."""
    return np.arange(T) * dt >= t0_s - TOL


WIDTH = {"q": 10, "f": 1, "p": N_PHASE, "a": N_AGE}


def layout() -> dict[str, tuple[str, int, int]]:
    """Where each per-follower field lives: name -> (block "f" float64 or "i" int64, first slot, width) on the
    last axis of the two blocks ``(B, F, slots)`` (one array per dtype, so the compiled loop takes two arrays,
    not twenty); the per-vehicle fields (kind "v") are arrays of their own."""
    out, used = {}, {"f": 0, "i": 0}
    for name, (kind, dtype, _) in FIELDS.items():
        if kind == "v":
            continue
        block = "i" if dtype is np.int64 else "f"
        out[name] = (block, used[block], WIDTH[kind])
        used[block] += WIDTH[kind]
    return out


LAYOUT = layout()
SLOTS = {b: sum(w for blk, _, w in LAYOUT.values() if blk == b) for b in ("f", "i")}


def new(B: int, F: int, N: int) -> dict[str, np.ndarray]:
    """Fresh accumulators, every array of :data:`FIELDS` at its initial value: views into the two blocks
    ``acc["_f"]``, ``acc["_i"]`` (see :func:`layout`), and the per-vehicle arrays."""
    blocks = {"f": np.zeros((B, F, SLOTS["f"])), "i": np.zeros((B, F, SLOTS["i"]), dtype=np.int64)}
    acc: dict[str, np.ndarray] = {"_f": blocks["f"], "_i": blocks["i"]}
    for name, (kind, dtype, init) in FIELDS.items():
        if kind == "v":
            acc[name] = np.full((B, N), init, dtype=dtype)
            continue
        block, start, width = LAYOUT[name]
        view = blocks[block][..., start] if kind == "f" else blocks[block][..., start:start + width]
        view[...] = init
        acc[name] = view
    return acc


def age_bin(age: np.ndarray) -> np.ndarray:
    """Index of each packet age's bin (``estimate.age_bins``), ``(...) -> (...)``."""
    return np.searchsorted(AGE_EDGES, age + TOL, side="right") - 1


def update(acc: dict[str, np.ndarray], k: int, dt: float, after: np.ndarray, band: np.ndarray, e: np.ndarray,
           d: np.ndarray, positions: np.ndarray, saturated: np.ndarray, received: np.ndarray,
           last_change: np.ndarray, period: int, stamp: np.ndarray | None = None) -> None:
    """Fold step k into ``acc`` in place (the numpy backend). ``after (T,)`` bool, ``band (B, 10)``, follower
    errors ``e (B, F, 10)``, estimate distances ``d (B, F)``, all vehicles' positions ``(B, N, 3)``, saturated
    ``(B, N)``, a packet fused at k ``received (B, F)`` with its stamp step ``stamp (B, F)`` (None: stamped at k,
    no delay), the latest command change at k ``last_change (B,)``. The age of information counts from the stamp of
    the newest packet fused (MATH §12.5)."""
    acc["last_out"][np.abs(e) > band[:, None, :]] = k
    rx = received
    prev_rx = acc["last_rx"].copy()
    acc["last_rx"][rx] = k if stamp is None else stamp[rx]
    if after[k]:
        ae = np.abs(e)
        np.maximum(acc["max_after"], ae, out=acc["max_after"])
        acc["sumsq"] += e * e
        if k >= 1 and after[k - 1]:
            dd = e - acc["prev_e"]
            np.maximum(acc["jit_max"], np.abs(dd), out=acc["jit_max"])
            acc["jit_sumsq"] += dd * dd
        acc["d_sumsq"] += d * d
        np.maximum(acc["d_max"], d, out=acc["d_max"])
        pos = np.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2])
        pos_abs = np.maximum(np.maximum(ae[..., 0], ae[..., 1]), ae[..., 2])
        # (B, F): 0 steady, 1 manoeuvring (a recent change, or one newer than the follower's last packet)
        p = estimate.is_manoeuvring(k, last_change[:, None], acc["last_rx"], period).astype(np.int64)
        for name, value in (("ph_pos_sumsq", pos * pos), ("ph_est_sumsq", d * d)):
            sel = np.take_along_axis(acc[name], p[..., None], 2)[..., 0] + value
            np.put_along_axis(acc[name], p[..., None], sel[..., None], 2)
        for name, value in (("ph_pos_max", pos_abs), ("ph_est_max", d)):
            sel = np.maximum(np.take_along_axis(acc[name], p[..., None], 2)[..., 0], value)
            np.put_along_axis(acc[name], p[..., None], sel[..., None], 2)
        np.put_along_axis(acc["ph_n"], p[..., None], np.take_along_axis(acc["ph_n"], p[..., None], 2) + 1, 2)
        age = k * dt - acc["last_rx"] * dt
        acc["aoi_sum"] += age
        if k >= 1:  # a received packet ends a sawtooth: its peak is the age just before the update
            acc["aoi_peak_sum"][rx] += k * dt - prev_rx[rx] * dt
            acc["aoi_peak_n"][rx] += 1
        which = age_bin(age)[..., None]  # (B, F, 1)
        cur = np.take_along_axis(acc["age_sumsq"], which, 2)[..., 0] + d * d
        np.put_along_axis(acc["age_sumsq"], which, cur[..., None], 2)
        np.put_along_axis(acc["age_n"], which, np.take_along_axis(acc["age_n"], which, 2) + 1, 2)
    if k >= 1 and after[k - 1]:
        bp = rx
        acc["bp_sum"][bp] += acc["prev_d"][bp]
        acc["bp_max"][bp] = np.maximum(acc["bp_max"][bp], acc["prev_d"][bp])
        acc["bp_n"][bp] += 1
    acc["prev_e"][...] = e
    acc["prev_d"][...] = d
    N = positions.shape[1]
    for i in range(N):
        for j in range(i + 1, N):
            diff = positions[:, i] - positions[:, j]
            dist = np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2])
            np.minimum(acc["min_sep"][:, i], dist, out=acc["min_sep"][:, i])
            np.minimum(acc["min_sep"][:, j], dist, out=acc["min_sep"][:, j])
    np.minimum(acc["min_z"], positions[..., 2], out=acc["min_z"])
    acc["sat_n"] += saturated


def follower_errors(eta_f: np.ndarray, eta_dot_f: np.ndarray, eta_d: np.ndarray, eta_dot_d: np.ndarray) -> np.ndarray:
    """e = [eta - eta_d (angles wrapped); eta_dot - eta_dot_d] as the kernel computes it, ``(..., 10)``."""
    e = np.concatenate([eta_f - eta_d, eta_dot_f - eta_dot_d], -1)
    a = e[..., ANGLES]
    e[..., ANGLES] = (a + np.pi) % (2.0 * np.pi) - np.pi
    return e


def _ratio(num: np.ndarray, n: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, num / np.maximum(n, 1), np.nan)


def finalise(acc: dict[str, np.ndarray], T: int, dt: float, n_after: int) -> dict[str, np.ndarray]:
    """The metric arrays: per follower and quantity ``(B, F, 10)`` (settle_time_s, max_abs_after, rmse,
    jitter_max, jitter_rms), per follower ``(B, F)`` (the estimate, phase and age metrics), per vehicle ``(B, N)``
    (``min_separation_m``, ``min_depth_m``, ``saturated_fraction``)."""
    lo = acc["last_out"]
    with np.errstate(invalid="ignore"):
        settle = np.where(lo < 0, 0.0, np.where(lo + 1 < T, (lo + 1) * dt, np.nan))
    out = {
        "settle_time_s": settle, "max_abs_after": acc["max_after"].copy(),
        "rmse": np.sqrt(acc["sumsq"] / max(n_after, 1)) if n_after else np.full(lo.shape, np.nan),
        "jitter_max": acc["jit_max"].copy() if n_after > 1 else np.full(lo.shape, np.nan),
        "jitter_rms": np.sqrt(acc["jit_sumsq"] / (n_after - 1)) if n_after > 1 else np.full(lo.shape, np.nan),
    }
    has = n_after > 0
    out["estimate_rmse_m"] = np.sqrt(acc["d_sumsq"] / n_after) if has else np.full(acc["d_sumsq"].shape, np.nan)
    out["estimate_max_m"] = acc["d_max"].copy() if has else np.full(acc["d_max"].shape, np.nan)
    out["estimate_before_packet_mean_m"] = _ratio(acc["bp_sum"], acc["bp_n"])
    out["estimate_before_packet_max_m"] = np.where(acc["bp_n"] > 0, acc["bp_max"], np.nan)
    for i, phase in enumerate(PHASES):
        n = acc["ph_n"][..., i]
        out[f"position_rmse_{phase}_m"] = np.sqrt(_ratio(acc["ph_pos_sumsq"][..., i], n))
        out[f"position_max_{phase}_m"] = np.where(n > 0, acc["ph_pos_max"][..., i], np.nan)
        out[f"estimate_rmse_{phase}_m"] = np.sqrt(_ratio(acc["ph_est_sumsq"][..., i], n))
        out[f"estimate_max_{phase}_m"] = np.where(n > 0, acc["ph_est_max"][..., i], np.nan)
    for i, (rmse_name, steps_name) in enumerate(zip(AGE_RMSE, AGE_STEPS, strict=True)):
        out[rmse_name] = np.sqrt(_ratio(acc["age_sumsq"][..., i], acc["age_n"][..., i]))
        out[steps_name] = acc["age_n"][..., i].copy()
    out["aoi_mean_s"] = acc["aoi_sum"] / n_after + dt / 2 if has else np.full(acc["aoi_sum"].shape, np.nan)
    out["aoi_peak_s"] = _ratio(acc["aoi_peak_sum"], acc["aoi_peak_n"])
    out["min_separation_m"] = acc["min_sep"].copy()
    out["min_depth_m"] = acc["min_z"].copy()
    out["saturated_fraction"] = acc["sat_n"] / T
    return out


# ---------------------------------------------------------------- evaluate's settings, and replaying a record

def row_bands(cfg: Config, names: list[str], E: int) -> np.ndarray:
    """The settling band of every row ``s * E + e``: the ideal bands for ideal rows, the loss bands otherwise,
    ``(S * E, 10)``."""
    m = cfg.metrics
    ideal = M.bands(m.band_position, m.band_angle, m.band_speed, m.band_rate)
    loss = M.bands(m.band_position_loss, m.band_angle, m.band_speed, m.band_rate)
    return np.array([ideal if names[b // E] == "ideal" else loss for b in range(len(names) * E)]).reshape(-1, 10)


def phase_period(cfg: Config) -> int:
    """The phase rule's recent-change window, one broadcast period, in steps."""
    return round(cfg.channel.broadcast_period_s / cfg.scenario.dt)


def stream_spec(cfg: Config, params, names: list[str], n: int) -> StreamSpec:
    """The streaming metrics' settings for a rollout of ``names`` x ``n`` episodes: the bands per row, t0 and the
    latest command change of every plan row, for the manoeuvring phase (DESIGN §9)."""
    lc = estimate.last_change(estimate.changes(params.plan.yaw_cmd, params.plan.dive_cmd))
    return StreamSpec(t0_s=cfg.metrics.t0_s, band=row_bands(cfg, names, n), last_change=lc, period=phase_period(cfg),
                      plan_rows=params.plan_rows)


def record_metrics(cfg: Config, rec, names: list[str], E: int) -> dict[str, np.ndarray]:
    """The streaming metrics replayed over a full record (one that a rollout did not stream, e.g. one built by
    hand): the same accumulators, step by step."""
    B, T, N, _ = rec.eta.shape
    band, lc = row_bands(cfg, names, E), estimate.last_change(estimate.changes(rec.yaw_cmd, rec.dive_cmd))
    dt = float(rec.t[1] - rec.t[0]) if T > 1 else cfg.scenario.dt
    after = after_mask(T, dt, cfg.metrics.t0_s)
    acc = new(B, N - 1, N)
    for k in range(T):
        e = follower_errors(rec.eta[:, k, 1:], rec.eta_dot[:, k, 1:], rec.eta_d[:, k, 1:], rec.eta_dot_d[:, k, 1:])
        diff = rec.hat[:, k, :, :3] - rec.eta[:, k, None, 0, :3]
        d = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2])
        received = rec.received[:, k] & bool(rec.broadcast[k])
        update(acc, k, dt, after, band, e, d, rec.eta[:, k, :, :3], rec.saturated[:, k], received, lc[:, k],
               phase_period(cfg))
    out = finalise(acc, T, dt, int(after.sum()))
    out["realised_loss_rate"] = realised_loss_rate(rec.broadcast, rec.received)
    return out

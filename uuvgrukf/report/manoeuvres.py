"""The figures of a scenario kind, from the saved time series (issue 10): the leader-estimate error against the
time since the last received packet, the errors around manoeuvre onsets, and the leader's plans.

The quantities are those of :mod:`uuvgrukf.analysis.estimate` (estimate error d, packet age, commanded-rate
changes), computed from the saved columns with the same functions, after ``metrics.t0_s``. A figure pools the
saved episodes and followers of one run; a sweep draws one panel per run of the kind.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uuvgrukf.analysis import estimate
from uuvgrukf.analysis.stats import LINK_FREE
from uuvgrukf.config import ESTIMATORS
from uuvgrukf.report import figures
from uuvgrukf.report.figure_data import Plot

COLUMNS = ("episode", "estimator", "vehicle", "t", "x", "y", "z", "hat_x", "hat_y", "hat_z", "e_x", "e_y", "e_z",
           "yaw_cmd", "dive_cmd", "received", "aoi_s")  # what these figures read from timeseries.parquet
AGE_STEP_S = 1.0  # width of the packet-age bins of the figure [s]
MIN_SAMPLES = 20  # a bin with fewer steps is not drawn
ONSET_WINDOW_S = (-8.0, 32.0)  # time relative to a manoeuvre onset [s]
MAX_TRACKS = 4  # leader plans drawn
XYZ = ["x", "y", "z"]


@dataclass(frozen=True)
class Saved:
    """The saved episodes of one estimator as arrays (E episodes, F followers, T steps)."""

    episodes: np.ndarray  # (E,)
    t: np.ndarray  # (T,)
    leader: np.ndarray  # (E, T, 3) the true leader position
    d: np.ndarray  # (E, F, T) leader-estimate error (3-D)
    pos: np.ndarray  # (E, F, T) follower position error (3-D)
    received: np.ndarray  # (E, F, T)
    aoi: np.ndarray  # (E, F, T) age of information: t - the stamp of the newest packet fused
    change: np.ndarray  # (E, T) commanded-rate changes


def saved_arrays(ts: pd.DataFrame) -> dict[str, Saved]:
    """Per estimator, its saved episodes (``ts``: :data:`COLUMNS` of :func:`load.read_saved`)."""
    out = {}
    for est, g in ts.sort_values(["estimator", "episode", "vehicle", "t"], kind="stable").groupby(
            "estimator", sort=False):
        episodes = np.unique(g["episode"].to_numpy())
        E, N = episodes.size, g["vehicle"].nunique()
        T = len(g) // (E * N)

        def arr(cols, E=E, N=N, T=T, g=g):
            return g[cols].to_numpy(float).reshape(E, N, T, -1)

        pos, hat, err = arr(XYZ), arr([f"hat_{q}" for q in XYZ]), arr([f"e_{q}" for q in XYZ])
        cmd = arr(["yaw_cmd", "dive_cmd"])[:, 0]
        out[str(est)] = Saved(
            episodes=episodes, t=g["t"].to_numpy(float)[:T], leader=pos[:, 0],
            d=estimate.distance(hat[:, 1:], pos[:, :1]), pos=np.linalg.norm(err[:, 1:], axis=-1),
            received=g["received"].to_numpy(bool).reshape(E, N, T)[:, 1:],
            aoi=g["aoi_s"].to_numpy(float).reshape(E, N, T)[:, 1:],
            change=estimate.changes(cmd[..., 0], cmd[..., 1]),
        )
    return out


@dataclass(frozen=True)
class Curves:
    """What the figures of one run show: per estimator, the error by packet age and around onsets."""

    age: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]  # (est, age, median, p5, p95)
    onset: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]  # (est, tau, mean d, mean position error)
    n_onsets: int
    tracks: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]  # (label, t, x, y, z)
    episodes: int  # saved episodes


def age_curve(s: Saved, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Median and 5-95 % of d per packet-age bin of :data:`AGE_STEP_S` (bins with >= MIN_SAMPLES steps); the age is
    the age of information (with a delay, a packet counts from its stamp once it is fused, not at its broadcast)."""
    after = s.t >= t0 - estimate.TOL
    age = s.aoi[..., after].ravel()
    d = s.d[..., after].ravel()
    idx = np.floor((age + estimate.TOL) / AGE_STEP_S).astype(int)
    rows = []
    for i in np.unique(idx):
        v = d[idx == i]
        if v.size >= MIN_SAMPLES:
            rows.append(((i + 0.5) * AGE_STEP_S, *np.percentile(v, [50, 5, 95])))
    a = np.array(rows).reshape(-1, 4)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3]


def onset_windows(s: Saved, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(tau, mean d, mean position error, onsets): means over the onsets after t0 whose whole window
    :data:`ONSET_WINDOW_S` lies in the run, and over the followers."""
    dt = float(s.t[1] - s.t[0]) if s.t.size > 1 else 1.0
    lags = np.arange(round(ONSET_WINDOW_S[0] / dt), round(ONSET_WINDOW_S[1] / dt) + 1)
    T = s.t.size
    ep, j = np.nonzero(s.change)
    keep = (s.t[j] >= t0 - estimate.TOL) & (j + lags[0] >= 0) & (j + lags[-1] < T)
    ep, j = ep[keep], j[keep]
    if not j.size:
        return lags * dt, np.array([]), np.array([]), 0
    steps = j[:, None] + lags  # (O, W)
    d = s.d[ep[:, None], :, steps]  # (O, W, F)
    pos = s.pos[ep[:, None], :, steps]
    return lags * dt, d.mean((0, 2)), pos.mean((0, 2)), int(j.size)


def curves(ts: pd.DataFrame, t0: float, tracks: int) -> Curves:
    """The :class:`Curves` of one run's saved time series, with the plans of its first ``tracks`` episodes."""
    saved = saved_arrays(ts)
    order = [e for e in ESTIMATORS if e in saved] + sorted(set(saved) - set(ESTIMATORS))
    age, onset, n = [], [], 0
    for est in order:
        s = saved[est]
        if est not in LINK_FREE:
            age.append((est, *age_curve(s, t0)))
        tau, d, pos, n = onset_windows(s, t0)
        if n:
            onset.append((est, tau, d, pos))
    first = saved[order[0]]
    shown = [(f"episode {int(e)}", first.t, *first.leader[i].T) for i, e in enumerate(first.episodes[:tracks])]
    return Curves(age, onset, n, shown, int(first.episodes.size))


def kind_plots(kind: str, runs: Sequence[tuple[str, Curves]], tag: str) -> tuple[list[Plot], list[str]]:
    """The figures of one scenario kind, one panel per run ``(panel title, curves)``; and what was skipped."""
    plots: list[Plot] = []
    skipped: list[str] = []
    saved = ", ".join(f"{c.episodes}" for _, c in runs)
    age = [(title, c.age) for title, c in runs if c.age]
    if age:
        plots.append(Plot(f"estimate_by_age{tag}", figures.error_by_age,
                          {"panels": age, "edges": [lo for _, lo, _ in estimate.AGE_BINS[1:]],
                           "title": f"{kind}: leader-estimate error against the time since the last packet"},
                          f"{kind}: leader-estimate error ||p̂ − p|| against the time since the follower's last "
                          f"received packet, median (line) and 5–95 % band, pooled over the saved episodes "
                          f"({saved}) and followers after t0, in {AGE_STEP_S:g}-s bins with at least {MIN_SAMPLES} "
                          f"steps; dashed lines: the edges of the summary's age bins."))
    else:
        skipped.append(f"{kind}: estimate-by-age figure: no saved time series of an estimator that uses the link")
    onset = [(title, c.onset, c.n_onsets) for title, c in runs if c.onset]
    if onset:
        plots.append(Plot(f"manoeuvre_onsets{tag}", figures.onset_errors,
                          {"panels": onset, "title": f"{kind}: errors around manoeuvre onsets"},
                          f"{kind}: mean over the manoeuvre onsets (a commanded yaw or dive rate changes; count in "
                          f"each panel) and followers of the leader-estimate error (top) and the follower position "
                          f"error (bottom) against the time from the onset; saved episodes, onsets after t0."))
    else:
        skipped.append(f"{kind}: onset figure: no manoeuvre onset after t0 in the saved episodes")
    title, first = runs[0]
    if first.tracks:
        plots.append(Plot(f"leader_plans{tag}", figures.leader_plans,
                          {"tracks": first.tracks, "title": f"{kind}: leader trajectories ({title})"},
                          f"{kind}: the leader's trajectory in {len(first.tracks)} saved episode(s) of {title} "
                          f"(north-east and depth against time; evaluate.save_timeseries sets how many are saved)."))
    return plots, skipped

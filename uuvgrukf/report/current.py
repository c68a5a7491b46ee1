"""The report's section on a current that changes (issue 23: ``current=gauss_markov`` or ``current.profile``): the
model and what the leader felt of it over every episode (summary.json's ``"current"``), and the speed and
direction each vehicle felt against time in the first saved episode (``figures/current.png``, from the time
series' ``current_n``, ``current_e``, ``current_d``). The paper's current (one direction, a slow sine on the speed,
the same at every depth) gets no section: it is the one MATH Eq. 3 and the run's config describe.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from uuvgrukf.report.document import Doc, fmt
from uuvgrukf.report.figure_data import Plot, uuv
from uuvgrukf.report.figures import _figure, _save  # the report's figure layout and atomic PNG writer
from uuvgrukf.report.load import Run, read_timeseries
from uuvgrukf.report.output import ReportDir
from uuvgrukf.schema import CURRENT_COLUMNS


def felt(ts: pd.DataFrame) -> tuple[str, np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]]] | None:
    """(the estimator shown, t ``(T,)``, vehicle -> (speed [m/s], direction [deg from north, unwrapped]) ``(T,)``
    each) of the first saved episode, or None when the time series has no current columns. The followers' depths,
    and so the current they feel under a profile, depend on the estimator: kf's rows where there are some."""
    if ts.empty or not set(CURRENT_COLUMNS) <= set(ts.columns):
        return None
    names = list(dict.fromkeys(ts["estimator"]))
    est = "kf" if "kf" in names else names[0]
    rows = ts[ts["estimator"] == est]
    out = {}
    for v, g in rows.groupby("vehicle", sort=True):
        n, e, d = (g[c].to_numpy(float) for c in CURRENT_COLUMNS)
        out[int(v)] = (np.sqrt(n * n + e * e + d * d), np.degrees(np.unwrap(np.arctan2(e, n))))
    return est, rows.loc[rows["vehicle"] == rows["vehicle"].min(), "t"].to_numpy(float), out


def draw_current(path: Path, t: np.ndarray, vehicles: dict[int, tuple[np.ndarray, np.ndarray]], title: str) -> Path:
    """Speed (top) and horizontal direction (bottom) of the current each vehicle felt, against time."""
    fig = _figure(11, 6.5, left=0.08, right=0.98, bottom=0.08, top=0.91, hspace=0.12)
    ax_s, ax_d = fig.subplots(2, 1, sharex=True)
    for v, (speed, direction) in vehicles.items():
        label = f"{uuv(v)} (leader)" if v == 0 else uuv(v)
        ax_s.plot(t, speed, linewidth=1.0, label=label)
        ax_d.plot(t, direction, linewidth=1.0, label=label)
    ax_s.set_ylabel("speed |V_c| [m/s]")
    ax_d.set_ylabel("direction [deg from north]")
    ax_d.set_xlabel("t [s]")
    for ax in (ax_s, ax_d):
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=8)
    fig.suptitle(title, fontsize=11, x=0.01, ha="left")
    return _save(fig, path)


def _range(r: object, unit: str) -> str:
    if isinstance(r, list | tuple) and len(r) == 2:
        return f"{fmt(r[0])} to {fmt(r[1])} {unit}"
    return f"{fmt(r)} {unit}" if isinstance(r, int | float) else "–"


def write(doc: Doc, outs: ReportDir, run: Run) -> None:
    """The section, for a run whose current changes (a Gauss-Markov process or a depth profile); nothing else."""
    record = run.summary.get("current") or {}
    if record.get("model") != "gauss_markov" and record.get("profile") is None:
        return
    cur = run.config.get("current") or {}
    doc.h(2, "The current")
    parts = []
    for key, what, unit in (("speed", "speed", "m/s"), ("direction_deg", "direction", "deg"),
                            ("vertical_deg", "vertical angle", "deg")):
        v = cur.get(key)
        if isinstance(v, dict):
            mu = v.get("mu") or 0.0
            std = v["sigma"] / np.sqrt(2 * mu) if mu > 0 else None
            parts.append(f"{what} Gauss-Markov: mean {fmt(v.get('mean'))} {unit}, stationary std "
                         f"{fmt(std)} {unit}, correlation time {fmt(1 / mu if mu > 0 else None)} s, within "
                         f"[{fmt(v.get('min'))}, {fmt(v.get('max'))}] {unit}")
        else:
            parts.append(f"{what} {fmt(v)} {unit} (constant)")
    profile = record.get("profile")
    if profile:
        pairs = ", ".join(f"{fmt(d)}: {fmt(f)}" for d, f in profile)
        parts.append(f"speed scaled by depth (depth m: factor) {pairs}, linear between, constant beyond")
    else:
        parts.append("the same current at every depth")
    at = record.get("at_leader") or {}
    parts.append(f"what the leader felt over the {run.summary.get('episodes')} episodes' plans: speed "
                 f"{_range(at.get('speed_mps'), 'm/s')}, vertical (down) {_range(at.get('down_mps'), 'm/s')}, "
                 f"direction swinging by up to {_range(at.get('direction_swing_deg'), 'deg')} within an episode")
    doc.ul(parts)
    series = felt(read_timeseries(run))
    if series is None:
        doc.p("No time series with the current was saved (evaluate.save_timeseries=0): nothing is drawn.")
        return
    est, t, vehicles = series
    plot = Plot("current", draw_current, {"t": t, "vehicles": vehicles, "title": "The current each vehicle felt"},
                f"Speed and direction (from north) of the current each vehicle felt at its own depth, first saved "
                f"episode (the followers of estimator {est}; a profile scales the speed, so the direction is the "
                f"same at every depth)"
                + ("; each episode draws its own Gauss-Markov current." if record.get("model") == "gauss_markov"
                   else "."))
    doc.img(outs.figure(plot), plot.caption)

"""The report's section on a recorded leader (scenario=replay, issue 21): the file and what cleaning did to it
(``tables/replay_cleaning.csv``), and the replayed track next to the leader's flown path, plan view and depth
against time (``figures/replay_track.png``).

What it reads: summary.json's ``"replay"`` (the file, its hash, the settings, every repair; see
:func:`uuvgrukf.sim.replay.replay_summary`), else the same record recomputed from the run's config where the
file is still there; the saved time series (the leader's plan ``d_x, d_y, d_z`` is the resampled track, its
``x, y, z`` the flown path); the recorded samples themselves when the file on disk still has the recorded hash.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from uuvgrukf.errors import UserError
from uuvgrukf.report.document import Doc, fmt
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.figures import finish_plan_depth, plan_depth_axes
from uuvgrukf.report.load import Run, read_timeseries
from uuvgrukf.report.output import ReportDir
from uuvgrukf.report.tables import Table

MODES = {
    "track": "the leader flies the resampled track as its plan with its own controller and plant, so its path (and "
             "every packet, which carries the simulated leader's state) differs from the recording by its tracking "
             "error",
    "kinematic": "the leader is the resampled track: its state at every step is the recorded motion itself, and "
                 "every packet carries it (its controller's thrust is computed but not applied)",
}


def _recorded(run: Run) -> tuple[dict | None, object | None]:
    """(the replay record, the cleaned track or None): summary.json's, else recomputed from the config."""
    from uuvgrukf.config import load
    from uuvgrukf.sim.replay import fit_for, replay_summary

    record = run.summary.get("replay")
    logger = logging.getLogger("uuvgrukf")
    level = logger.level
    logger.setLevel(logging.ERROR)  # evaluate logged the repairs; the report shows them in its table
    try:
        cfg = load(run.config)  # reads and cleans the track again, where it still is
        fit = fit_for(cfg.scenario.replay)
        record = record or replay_summary(cfg)
    except UserError:
        return record, None
    finally:
        logger.setLevel(level)
    same = record is not None and record.get("sha256") == fit.track.sha256
    return record, fit.track if same else None


def cleaning_table(record: dict) -> Table:
    """One row per repair: what, where (row, t), how large, what was done."""
    rows = []
    for e in record.get("events") or []:
        size = {"gap": ("gap_s", "s"), "jump": ("jump_m", "m"), "outlier": ("offset_m", "m")}.get(e.get("kind"))
        rows.append({"kind": e.get("kind"), "action": e.get("action"),
                     "row": e.get("row") if "row" in e else ", ".join(map(str, e.get("rows") or [])),
                     "t_s": e.get("t_s"), "count": e.get("count", 1),
                     "size": e.get(size[0]) if size else None, "unit": size[1] if size else "",
                     "added_speed_mps": e.get("added_speed_mps")})
    frame = pd.DataFrame(rows, columns=["kind", "action", "row", "t_s", "count", "size", "unit", "added_speed_mps"])
    return Table("replay_cleaning", frame, [
        ("repair", lambda r: f"{r['kind']} ({r['action']})"), ("row(s)", lambda r: str(r["row"])),
        ("t [s]", lambda r: fmt(r["t_s"])), ("count", lambda r: str(r["count"])),
        ("size", lambda r: "" if r["size"] is None or pd.isna(r["size"]) else f"{fmt(r['size'])} {r['unit']}"),
        ("added speed [m/s]", lambda r: fmt(r["added_speed_mps"]))])


def draw_track(path: Path, samples, t, plan, flown, events: list[dict], title: str) -> Path:
    """Plan view (east horizontal, north up) and depth against time: the recorded samples as logged (dots, where
    given; the usable rows, outliers left out, jumps not yet smoothed), the resampled track (the plan) and the
    leader's flown path; smoothed jumps and bridged gaps marked."""
    fig, ax_xy, ax_z = plan_depth_axes()
    if samples is not None:
        st, sx = samples
        ax_xy.plot(sx[:, 1], sx[:, 0], ".", color="0.55", markersize=2.5, label="recorded samples, as logged")
        ax_z.plot(st, sx[:, 2], ".", color="0.55", markersize=2.5, label="recorded samples, as logged")
    ax_xy.plot(plan[:, 1], plan[:, 0], color="tab:blue", linewidth=1.2, label="replayed track (the plan)")
    ax_xy.plot(flown[:, 1], flown[:, 0], color="tab:red", linewidth=0.9, linestyle="--", label="leader, flown")
    ax_xy.plot(plan[:1, 1], plan[:1, 0], "o", color="tab:blue", markersize=4)
    ax_z.plot(t, plan[:, 2], color="tab:blue", linewidth=1.2, label="replayed track (the plan)")
    ax_z.plot(t, flown[:, 2], color="tab:red", linewidth=0.9, linestyle="--", label="leader, flown")
    for e in events:
        if e.get("kind") in ("jump", "gap") and e.get("t_s") is not None:
            ax_z.axvline(e["t_s"], color="tab:orange" if e["kind"] == "jump" else "tab:purple", alpha=0.5,
                         linewidth=0.8)
    return finish_plan_depth(fig, ax_xy, ax_z, path, title, t_label="t [s] (track time)")


def _leader(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(t, plan, flown) ``(T,)``, ``(T, 3)``, ``(T, 3)`` of the leader in the first saved episode, or None."""
    ts = read_timeseries(run)
    if ts.empty:
        return None
    lead = ts[(ts["vehicle"] == 0) & (ts["estimator"] == ts["estimator"].iloc[0])]
    flown = lead[["x", "y", "z"]].to_numpy(float)
    return lead["t"].to_numpy(float), flown - lead[["e_x", "e_y", "e_z"]].to_numpy(float), flown  # e = flown - plan


def write(doc: Doc, outs: ReportDir, run: Run) -> None:
    """The section, for a replay run (nothing for the other kinds)."""
    if run.kind != "replay":
        return
    record, track = _recorded(run)
    rp = (run.config.get("scenario") or {}).get("replay") or {}
    doc.h(2, "A recorded leader")
    if record is None:
        doc.p(f"The run replayed `{rp.get('path')}`, which is no longer readable here and summary.json holds no "
              f"record of it: nothing more to show.")
        return
    mode = record.get("mode", rp.get("mode"))
    start = float(record.get("start_s") or 0.0)
    doc.ul([
        f"file `{record.get('path')}`, SHA-256 `{record.get('sha256')}`"
        + ("" if track is not None else " (the file here differs or is gone: its samples are not drawn)"),
        f"{record.get('samples')} usable samples over {fmt(record.get('duration_s'))} s"
        + (f", tangent plane at lat {record['origin_latlon'][0]}, lon {record['origin_latlon'][1]}"
           if record.get("origin_latlon") else "")
        + f"; the run: {fmt(record.get('duration_s_run'))} s from {fmt(start)} s",
        f"mode `{mode}`: {MODES.get(mode, 'unknown to this report')}",
        f"attitude `{record.get('attitude')}`; smoothing spline with cut-off period {fmt(record.get('smooth_s'))} s; "
        f"gaps bridged up to {fmt(record.get('max_gap_s'))} s; jumps over {fmt(record.get('max_speed_mps'))} m/s "
        + (f"smoothed over {fmt(record.get('jump_window_s'))} s" if record.get("jumps") == "smooth" else "refused"),
    ])
    events = list(record.get("events") or [])
    if events:
        table = cleaning_table(record)
        outs.table(table)
        doc.p("What cleaning did (`tables/replay_cleaning.csv`):")
        doc.table(table)
    else:
        doc.p("Cleaning changed nothing: no missing values, repeated rows, gaps, outliers or jumps.")
    leader = _leader(run)
    if leader is None:
        doc.p("No time series was saved (evaluate.save_timeseries=0): the flown path is not drawn.")
        return
    t, plan, flown = leader
    dev = np.linalg.norm(flown - plan, axis=-1)
    samples = None
    if track is not None:
        sel = (track.t >= start - 1e-9) & (track.t <= start + t[-1] + 1e-9)
        samples = (track.t[sel], track.logged[sel])
    title = f"Recorded leader: {Path(record['path']).name}"
    plot = Plot("replay_track", draw_track, {"samples": samples, "t": t + start, "plan": plan, "flown": flown,
                                             "events": events, "title": title},
                f"The replayed track (the resampled recording, the leader's plan) and the leader's flown path, first "
                f"saved episode; left plan view, right depth against the track's time; grey dots the usable samples "
                f"as logged (before their jumps were smoothed), vertical lines smoothed jumps (orange) and bridged "
                f"gaps (purple). Flown − track: max {fmt(float(dev.max()))} m, RMS "
                f"{fmt(float(np.sqrt((dev**2).mean())))} m.")
    doc.img(outs.figure(plot), plot.caption)

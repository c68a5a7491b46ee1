"""Where relay pays on a shared medium (issue 19, ``make mac``): the part of a sweep report for jobs with
``channel.mac=aloha|tdma``, over the modem (``channel``), the MAC and ``channel.relay``.

Per job, estimator that uses the link (:data:`stats.LINK_FREE` left out) and follower: the leader's packets lost
by cause and the relay share (summary.json's ``"link"``, pooled over the run's episodes and broadcasts: evaluate
records no per-episode value of them, so they have no interval), and from metrics.parquet the leader information
lost after the relay, the mean and peak AoI, the leader-estimate RMSE and the follower max error, mean [95 %
interval] over episodes (:func:`uuvgrukf.report.medium.follower_stats`). Per job and estimator the same for the
worst follower (the run's comparison, :mod:`uuvgrukf.analysis.stats`; the information loss is the mean over the
followers, as the comparison's loss rate).

Relay on against relay off, paired: two jobs pair when their resolved configs differ in ``channel.relay`` alone
(bookkeeping keys left out: threads, progress, saving, chunking, the estimator list). Episode e of both flies the
same drawn plan with the same draws of the streams "medium" and "link", so per episode and follower (and for the
worst follower) the difference relay on - relay off of each metric is taken, and its mean with a Student-t 95 %
interval (:func:`stats.episode_stats`, signed). The verdict, per row (the constants are the rule, not results):
relay **pays** where the whole interval of the difference of the leader-estimate RMSE, or else of the mean AoI,
lies below 0, **costs** where it lies above 0, and is **even** otherwise.

CSV: ``tables/medium_sweep.csv`` (per job, estimator and follower), ``tables/medium_jobs.csv`` (per job and
estimator, the worst follower), ``tables/medium_relay.csv`` (the paired differences).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from uuvgrukf.analysis import stats
from uuvgrukf.analysis.stats import LINK_FREE, REFERENCE, EpisodeStats
from uuvgrukf.config import ESTIMATORS, GRU_ESTIMATORS
from uuvgrukf.report import medium, tables
from uuvgrukf.report.document import Doc, fmt, fmt_stats
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.link_sweep import modem_name
from uuvgrukf.report.load import Run
from uuvgrukf.report.output import ReportDir

Value = Callable[[Run, str], object]  # a job's value of a key (sweep.job_value)
PAIRED_METRICS = ("realised_loss_rate", "aoi_mean_s", "aoi_peak_s", "estimate_rmse_m", "max_position_error_m")
WORST = "worst"  # the follower column of the worst-follower rows
SETTINGS = ["kind", "leader", "modem", "mac", "relay"]
IGNORED = ("threads",)  # what pairing ignores: bookkeeping, and the key that differs
IGNORED_IN = {"evaluate": ("progress", "save_timeseries", "chunk_episodes", "estimators"), "channel": ("relay",)}


def _counts_as_int(frame: pd.DataFrame) -> pd.DataFrame:
    """Episode counts stay integers in the CSV, with an empty cell where missing."""
    return frame.astype({c: "Int64" for c in frame.columns if c.endswith(("_n", "_n_nan"))})


def applies(runs: Sequence[Run]) -> bool:
    """True when a run of the sweep puts every vehicle on the water (channel.mac=aloha|tdma)."""
    return any(medium.uses_medium(r.config) for r in runs)


def settings(run: Run, value: Value) -> dict[str, object]:
    """Scenario kind, leader, modem, MAC and relay of a run (from its resolved config)."""
    ch = run.config.get("channel") or {}
    return {"kind": run.kind, "leader": run.leader, "modem": modem_name(run, value), "mac": medium.mac_of(run.config),
            "relay": bool(ch.get("relay"))}


def users(run: Run) -> list[str]:
    return [e for e in run.estimators if e not in LINK_FREE]


def _pooled(summary: Mapping, estimator: str, packets: int) -> dict[str, float]:
    """The leader's packets lost by cause (shares of every follower's packets) and the relay share (of every
    received leader state) of ``estimator``, pooled over its followers."""
    by = (summary.get("link") or {}).get(estimator) or {}
    lost = {c: sum(int((f.get("lost_by_cause") or {}).get(c, 0)) for f in by.values()) for c in medium.CAUSES}
    total = packets * len(by)
    received = [(1.0 - float(f["loss_rate"])) * packets for f in by.values() if f.get("loss_rate") is not None]
    relayed = [r * float(f["relay_share"]) for r, f in zip(received, by.values(), strict=False)
               if f.get("relay_share") is not None]
    out = {f"{c}_share": lost[c] / total if total else math.nan for c in medium.CAUSES}
    out["relay_share"] = sum(relayed) / sum(received) if received and sum(received) > 0 else math.nan
    return out


def _packets(run: Run) -> int:
    ch = run.summary.get("channel") or run.config.get("channel") or {}
    return int(run.summary["episodes"]) * medium.n_broadcasts(run.summary, float(ch.get("broadcast_period_s", 4.0)))


def follower_frame(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value) -> pd.DataFrame:
    """``tables/medium_sweep.csv``: per job, estimator and follower the :func:`medium.cause_frame` row."""
    frames = []
    for meta, run in entries:
        if not medium.uses_medium(run.config):
            continue
        f = medium.cause_frame(run, users(run))
        if f.empty:
            continue
        front = {"job": meta.get("job"), **settings(run, value)}
        f.insert(0, "design", [(run.predictor_design or "") if e in GRU_ESTIMATORS else "" for e in f["estimator"]])
        frames.append(tables.with_columns(f, front))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def job_frame(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value) -> pd.DataFrame:
    """``tables/medium_jobs.csv``: per job and link-using estimator, the pooled causes and relay share and the
    worst follower's statistics (the run's comparison)."""
    rows = []
    for meta, run in entries:
        if not medium.uses_medium(run.config):
            continue
        comparison, packets = run.comparison(), _packets(run)
        for est in users(run):
            row: dict[str, object] = {"job": meta.get("job"), **settings(run, value), "estimator": est,
                                      "design": (run.predictor_design or "") if est in GRU_ESTIMATORS else ""}
            row |= _pooled(run.summary, est, packets)
            for m in PAIRED_METRICS:
                row |= tables.stats_columns(m, (comparison.get(est) or {}).get(m))
            rows.append(row)
    return _counts_as_int(pd.DataFrame(rows)) if rows else pd.DataFrame()


def pair_key(config: Mapping) -> str:
    """The resolved config without :data:`IGNORED` and :data:`IGNORED_IN` (``channel.relay`` among them): two jobs
    pair when equal."""
    c = {k: v for k, v in config.items() if k not in IGNORED}
    for group, keys in IGNORED_IN.items():
        c[group] = {k: v for k, v in (c.get(group) or {}).items() if k not in keys}
    return json.dumps(c, sort_keys=True, default=str)


def pairs(runs: Sequence[Run]) -> list[tuple[Run, Run]]:
    """(relay off, relay on) for every two medium runs that :func:`pair_key` pairs, in the runs' order."""
    off: dict[str, Run] = {}
    for r in runs:
        if medium.uses_medium(r.config) and not (r.config.get("channel") or {}).get("relay"):
            off.setdefault(pair_key(r.config), r)
    return [(off[k], r) for r in runs
            if medium.uses_medium(r.config) and (r.config.get("channel") or {}).get("relay")
            and (k := pair_key(r.config)) in off]


def per_episode(run: Run, estimator: str, metric: str, follower: int | None) -> pd.Series:
    """One value per episode of a :data:`stats.COLUMNS` column: of follower ``follower`` (vehicle index), or of
    the worst follower (None) by the column's own reduction over the followers."""
    c = stats.COLUMNS[metric]
    rows = run.metrics if follower is None else run.metrics[run.metrics["vehicle"] == follower]
    return stats.episode_values(rows, estimator, c.metric, c.quantities, c.over_quantities,
                                c.over_followers if follower is None else "max")


def paired_frame(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value) -> pd.DataFrame:
    """``tables/medium_relay.csv``: per pair, estimator run by both and follower (``worst`` first), the paired
    difference relay on - relay off of each :data:`PAIRED_METRICS` (``diff_<metric>_*``), relay off's mean
    (``off_<metric>_mean``) and the verdict (module docstring)."""
    meta = {id(r): m for m, r in entries}
    rows = []
    for off, on in pairs([r for _, r in entries]):
        followers = sorted(int(v) for v in on.metrics["vehicle"].unique() if v > 0)
        for est in (e for e in users(on) if e in users(off)):
            for f in (None, *followers):
                row: dict[str, object] = {"job_off": meta[id(off)].get("job"), "job_on": meta[id(on)].get("job"),
                                          **{k: v for k, v in settings(on, value).items() if k != "relay"},
                                          "estimator": est,
                                          "design": (on.predictor_design or "") if est in GRU_ESTIMATORS else "",
                                          "follower": WORST if f is None else f"UUV{f + 1}"}
                for m in PAIRED_METRICS:
                    a, b = per_episode(on, est, m, f), per_episode(off, est, m, f)
                    row |= tables.stats_columns(f"diff_{m}", stats.episode_stats(a - b.reindex(a.index), signed=True))
                    row[f"off_{m}_mean"] = float(b.mean()) if b.size else math.nan
                row["verdict"] = verdict(row)
                rows.append(row)
    return _counts_as_int(pd.DataFrame(rows)) if rows else pd.DataFrame()


def _diff(row: Mapping, metric: str) -> EpisodeStats | None:
    n = row.get(f"diff_{metric}_n")
    if n is None or n is pd.NA or (isinstance(n, float) and math.isnan(n)):
        return None
    return EpisodeStats(row[f"diff_{metric}_mean"], (row[f"diff_{metric}_ci_low"], row[f"diff_{metric}_ci_high"]),
                        row[f"diff_{metric}_worst"], int(n), int(row[f"diff_{metric}_n_nan"]))


def verdict(row: Mapping) -> str:
    """pays / costs / even from the paired differences of one row (module docstring)."""
    for m, what in (("estimate_rmse_m", "estimate RMSE"), ("aoi_mean_s", "mean AoI")):
        s = _diff(row, m)
        if s is None or s.n < 2 or not all(math.isfinite(x) for x in s.ci95):
            continue
        if s.ci95[1] < 0:
            return f"pays ({what})"
        if s.ci95[0] > 0:
            return f"costs ({what})"
    return "even"


def _name(row: Mapping) -> str:
    return tables.estimator_cell(row)


def _on(row: Mapping) -> str:
    return "on" if row["relay"] else "off"


def _cause_cells() -> list[tuple[str, tables.Cell]]:
    """The shares of the leader's broadcasts lost directly by each cause, and the relay share."""
    cells: list[tuple[str, tables.Cell]] = [(f"lost: {c}", lambda r, c=c: fmt(r[f"{c}_share"])) for c in medium.CAUSES]
    return [*cells, ("relay share", lambda r: fmt(r["relay_share"]))]


def _order(frame: pd.DataFrame, extra: Sequence[str]) -> pd.DataFrame:
    rank = frame["estimator"].map(lambda e: ESTIMATORS.index(e) if e in ESTIMATORS else len(ESTIMATORS))
    keys = [k for k in ["kind", "modem", "mac", *extra] if k in frame.columns]
    return frame.assign(_rank=rank).sort_values([*keys[:3], "_rank", *keys[3:]], kind="stable").drop(columns="_rank")


def link_table(frame: pd.DataFrame) -> tables.Table:
    """Per modem, MAC, relay and follower, the medium as the reference estimator (kf, else the first) met it."""
    ref = REFERENCE if (frame["estimator"] == REFERENCE).any() else str(frame["estimator"].iloc[0])
    rows = frame[frame["estimator"] == ref].sort_values(["kind", "modem", "mac", "relay", "follower"], kind="stable")
    return tables.Table(None, rows.reset_index(drop=True), [
        ("kind", tables.text("kind")), ("modem", tables.text("modem")), ("MAC", tables.text("mac")),
        ("relay", _on), ("follower", tables.text("follower")), *_cause_cells(),
        *((title, tables.stats_cell(k)) for k, title in medium.FOLLOWER_STATS[:3])])


def jobs_table(frame: pd.DataFrame) -> tables.Table:
    rows = _order(frame, ["relay"]).reset_index(drop=True)
    return tables.Table(None, rows, [
        ("modem", tables.text("modem")), ("MAC", tables.text("mac")),
        ("relay", _on), ("estimator", _name), *_cause_cells(),
        ("leader info lost (mean of followers)", tables.stats_cell("realised_loss_rate")),
        *((f"{title}, worst follower", tables.stats_cell(k)) for k, title in medium.FOLLOWER_STATS[1:])])


def relay_table(frame: pd.DataFrame) -> tables.Table:
    def diff(m: str, pct: bool = False) -> tables.Cell:
        def cell(r: Mapping) -> str:
            s = _diff(r, m)
            text = fmt_stats(s)
            base = r[f"off_{m}_mean"]
            if pct and s is not None and s.n and math.isfinite(base) and base > 0:
                text += f" ({100 * s.mean / base:+.0f} %)"
            return text
        return cell
    rows = _order(frame, []).reset_index(drop=True)
    return tables.Table(None, rows, [
        ("modem", tables.text("modem")), ("MAC", tables.text("mac")), ("estimator", _name),
        ("follower", tables.text("follower")), ("Δ leader info lost", diff("realised_loss_rate")),
        ("Δ mean AoI [s]", diff("aoi_mean_s", True)), ("Δ mean peak AoI [s]", diff("aoi_peak_s", True)),
        ("Δ leader-estimate RMSE [m]", diff("estimate_rmse_m", True)),
        ("Δ follower max error [m]", diff("max_position_error_m", True)), ("relay", tables.text("verdict"))])


def draw_paired(path, panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]]]],
                labels: Sequence[str], title: str):
    """One panel per (title, series): a series is (label, mean (n,), low (n,), high (n,)) over the ``labels``
    (followers), drawn as points with their 95 % intervals beside a zero line."""
    from uuvgrukf.report.figures import _figure, _save

    fig = _figure(max(7.0, 5.2 * len(panels)), 4.6, left=0.09, right=0.98, bottom=0.12, top=0.78, wspace=0.3)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, series) in zip(axes, panels, strict=True):
        x = np.arange(len(labels), dtype=float)
        for i, (label, mean, lo, hi) in enumerate(series):
            dx = (i - (len(series) - 1) / 2) * 0.12
            ax.errorbar(x + dx, mean, yerr=np.stack([mean - lo, hi - mean]), fmt="o", markersize=4, capsize=2.5,
                        linewidth=0.9, color=f"C{i % 10}", label=label)
        top = max((float(np.nanmax(np.abs(np.concatenate([lo, hi])))) for _, _, lo, hi in series
                   if np.isfinite(np.concatenate([lo, hi])).any()), default=0.0)
        if top > 0:  # the far follower's difference dwarfs the near ones': linear within 1 % of the largest
            ax.set_yscale("symlog", linthresh=0.01 * top)
        ax.axhline(0.0, color="0.4", linewidth=0.8)
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper right", bbox_to_anchor=(0.98, 0.92), ncols=min(4, len(names)), fontsize=7)
    fig.suptitle(title, fontsize=10, x=0.01, ha="left")
    return _save(fig, path)


def paired_plots(frame: pd.DataFrame) -> list[Plot]:
    """Per scenario kind and metric (mean AoI, leader-estimate RMSE): one panel per modem, the paired difference
    relay on - off per follower, one series per MAC and estimator."""
    out = []
    for kind, g in frame.groupby("kind", sort=False):
        labels = list(dict.fromkeys(g["follower"]))
        for m, what, unit in (("aoi_mean_s", "mean AoI", "s"), ("estimate_rmse_m", "leader-estimate RMSE", "m")):
            panels = []
            for modem, h in g.groupby("modem", sort=False):
                series = []
                for (mac, est), s in h.groupby(["mac", "estimator"], sort=False):
                    s = s.set_index("follower").reindex(labels)
                    series.append((f"{mac}, {est}", *(s[f"diff_{m}_{k}"].to_numpy(float)
                                                      for k in ("mean", "ci_low", "ci_high"))))
                panels.append((f"{modem}: Δ {what} [{unit}]", series))
            out.append(Plot(f"medium_relay_{m}_{kind}", draw_paired,
                            {"panels": panels, "labels": labels,
                             "title": f"Relay on − off, paired per episode: {what} ({kind})"},
                            f"Relay on − relay off, per episode of the same plan and draws: the {what}, mean with "
                            f"its Student-t 95 % interval, per follower (worst: the worst follower of each "
                            f"episode), one panel per modem, one series per MAC and estimator; below zero, the "
                            f"relay lowers it. Symmetric-log axis, linear within 1 % of the panel's largest "
                            f"value."))
    return out


def _timelines(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value) -> tuple[list, list, list[str]]:
    """One :func:`medium.frame_timeline` per MAC: of the first job with that MAC that saved a timeseries."""
    frames, counts, skipped, seen = [], [], [], set()
    for meta, run in entries:
        mac = medium.mac_of(run.config)
        if mac == "leader_only" or mac in seen:
            continue
        s = settings(run, value)
        got = medium.run_timeline(run, users(run), f"{mac}, {s['modem']}, relay {_on(s)}, job {meta.get('job')}")
        if isinstance(got, str):
            skipped.append(f"{mac}: {got}")
            continue
        seen.add(mac)
        frames.append(got[0])
        counts.append(got[1])
    return frames, counts, skipped


def write(doc: Doc, outs: ReportDir, entries: Sequence[tuple[Mapping[str, object], Run]], value: Value,
          level: int = 2) -> None:
    """The section: the medium per modem, MAC, relay and follower; the estimators per job; relay on against off,
    paired; the figures (heading ``level``)."""
    followers, jobs = follower_frame(entries, value), job_frame(entries, value)
    if followers.empty:
        return
    outs.table(tables.Table("medium_sweep", followers, []))
    outs.table(tables.Table("medium_jobs", jobs, []))
    doc.h(level, "The shared medium: where relay pays")
    doc.p("Every vehicle transmits once per frame (channel.mac; MATH §12.4): the leader's packet to a follower is "
          "lost when the follower is transmitting (deaf), when another packet overlaps it there (collision) or by "
          "the link itself (channel). Per modem, MAC, relay and follower (the medium as "
          f"{REFERENCE if (followers['estimator'] == REFERENCE).any() else followers['estimator'].iloc[0]} met it; "
          "every estimator in `tables/medium_sweep.csv`): the share of the leader's broadcasts lost directly by "
          "each cause and the share of the leader states received that came by relay (pooled over the run; no "
          "interval: evaluate records no per-episode value), then mean [95 % interval] over episodes of the "
          "leader information lost (reached the follower neither directly nor by relay) and the age of "
          "information:")
    doc.table(link_table(followers))
    doc.p("Per job and estimator (`tables/medium_jobs.csv`): the causes and relay share pooled over the followers, "
          "the information lost (mean over the followers) and the worst follower's AoI, leader-estimate RMSE and "
          "max position error, mean [95 % interval] over episodes:")
    doc.table(jobs_table(jobs))
    paired = paired_frame(entries, value)
    if paired.empty:
        doc.p("Relay on against off: no two jobs differ in channel.relay alone.")
    else:
        outs.table(tables.Table("medium_relay", paired, []))
        doc.p("**Where relay pays.** Relay on − relay off, per episode of the same plan and the same draws "
              "(`tables/medium_relay.csv`): mean [Student-t 95 % interval] of the difference, and in % of relay "
              "off's mean; per follower, and for the worst follower of each episode (its information loss: the "
              "mean over the followers, as in the comparison). The rule "
              "(`uuvgrukf/report/medium_sweep.py`): relay **pays** where the whole interval of the difference of "
              "the leader-estimate RMSE, or else of the mean AoI, lies below 0, **costs** where it lies above 0, "
              "**even** otherwise.")
        doc.table(relay_table(paired))
        for plot in paired_plots(paired):
            doc.img(outs.figure(plot), plot.caption)
    frames, counts, skipped = _timelines(entries, value)
    if frames:
        plot = medium.timeline_plot(frames, counts)
        doc.img(outs.figure(plot), plot.caption)
    if skipped:
        doc.p("Skipped: " + "; ".join(skipped) + ".")

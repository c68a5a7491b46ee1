"""Where each estimator breaks on a physical link (issue 18, ``make link``): the part of a sweep report for jobs
that differ in the modem (``channel``, e.g. the acoustic presets), the formation spacing L
(``formation.distance``) or the delay compensation (``kalman.delay_compensation``).

Per job and estimator that uses the link (:data:`stats.LINK_FREE` left out), the episode statistics evaluate
recorded in its comparison (mean and 95 % interval over episodes of the worst follower, :mod:`analysis.stats`):
the leader-estimate RMSE, the follower max position error, the realised loss (mean over the followers), the age of
information (time average and mean peak); and summary.json's ``"link"`` mean delay, SNR and range (each the
mean over the run's packets, averaged over the followers: evaluate records no per-episode value of them, so they
have no interval).

The rule, per (scenario kind, leader, modem, compensation, estimator) over the swept spacings, computed from
those statistics (the constants are the rule, not results):

- it **breaks** at the first spacing L where the whole 95 % interval of the leader-estimate RMSE or of the
  follower max position error lies above :data:`BREAK_FRACTION` x L (the follower keeps a formation distorted by
  more than a tenth of its size), or the interval of the realised loss lies above :data:`LOSS_LIMIT` (the link
  no longer delivers most packets);
- it **degrades** at the first spacing L above the smallest swept one, L_0, where the interval of the
  leader-estimate RMSE lies above :data:`DEGRADE_FACTOR` x the upper end of its interval at L_0 (the link's range
  dependence shows, whether or not it matters at that spacing).

"The whole interval above" makes each verdict hold at 95 % confidence, not on the mean alone; with one episode
the interval is the value itself. Learned prediction against kf: the paired difference estimator - kf per
episode within each job (:func:`stats.paired`, Student-t intervals), for the GRU estimators of jobs that ran kf.

CSV: ``tables/link_sweep.csv`` (every job and estimator: settings, statistics, link means),
``tables/link_breaks.csv`` (the rule per group), ``tables/link_learned.csv`` (the paired differences).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from uuvgrukf.analysis.stats import LINK_FREE, REFERENCE, EpisodeStats
from uuvgrukf.config import ESTIMATORS, GRU_ESTIMATORS
from uuvgrukf.report import figures, tables
from uuvgrukf.report.document import Doc, fmt, fmt_stats
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.load import Run
from uuvgrukf.report.output import ReportDir

BREAK_FRACTION = 0.1  # of the spacing L: the bound on the leader-estimate RMSE and the follower max error
LOSS_LIMIT = 0.5  # realised loss rate above which the link has broken
DEGRADE_FACTOR = 2.0  # leader-estimate RMSE against the smallest spacing's
METRICS = {"estimate_rmse_m": "leader-estimate RMSE [m]", "max_position_error_m": "follower max error [m]",
           "realised_loss_rate": "realised loss", "aoi_mean_s": "mean AoI [s]", "aoi_peak_s": "mean peak AoI [s]"}
SHORT = {"estimate_rmse_m": "estimate RMSE", "max_position_error_m": "max error"}
LINK_MEANS = ("delay_mean_s", "snr_mean_db", "range_mean_m")  # summary.json "link", per follower
LINK_KEYS = ("channel", "formation.distance", "kalman.delay_compensation")  # what this part sorts the jobs by
GROUP = ["kind", "leader", "modem", "variant", "compensation", "estimator", "design"]  # one break verdict each
Value = Callable[[Run, str], object]  # a job's value of a key (sweep.job_value)


def modem_name(run: Run, value: Value) -> str:
    """The modem a run used: the ``channel`` preset it chose (its sweep record or overrides), else a
    description of its resolved channel (kind, bit rate or loss rate, delay)."""
    chosen = value(run, "channel")
    if isinstance(chosen, str):
        return chosen
    c = run.config.get("channel") or {}
    kind = str(c.get("kind", "?"))
    if kind == "acoustic":
        return f"acoustic {c.get('bitrate_bps')} bps"
    delay = c.get("delay_s") or 0.0
    return f"{kind} loss {c.get('loss_rate')}" + (f" delay {delay:g} s" if delay else "")


def settings(run: Run, value: Value, others: Sequence[str] = ()) -> dict[str, object]:
    """The link settings of a run: scenario kind, leader, modem, spacing L [m], delay compensation, and the
    ``variant``: its values of the ``others`` (the sweep's other varying keys, e.g. ``channel.mac``), so that
    jobs that differ in them are never taken for one another."""
    comp = value(run, "kalman.delay_compensation")
    return {"kind": run.kind, "leader": run.leader, "modem": modem_name(run, value),
            "variant": ", ".join(f"{k}={value(run, k)}" for k in others),
            "spacing_m": float(value(run, "formation.distance")), "compensation": bool(comp)}


def varies_link(runs: Sequence[Run], value: Value) -> bool:
    """True when the runs differ in the spacing or the delay compensation, or in the modem where one of them
    flies an acoustic link (a sweep of Bernoulli loss rates or loss models alone is not a link sweep)."""
    seen = [settings(r, value) for r in runs]
    acoustic = any((r.config.get("channel") or {}).get("kind") == "acoustic" for r in runs)
    keys = ("spacing_m", "compensation", *(("modem",) if acoustic else ()))
    return any(len({str(s[k]) for s in seen}) > 1 for k in keys)


def _link_means(summary: Mapping, estimator: str) -> dict[str, float]:
    """summary.json ``link``'s means for ``estimator``, averaged over its followers (NaN where none)."""
    by = (summary.get("link") or {}).get(estimator) or {}
    out = {}
    for k in LINK_MEANS:
        v = [float(f[k]) for f in by.values() if isinstance(f.get(k), (int, float)) and math.isfinite(f[k])]
        out[k] = float(np.mean(v)) if v else math.nan
    return out


def estimator_frame(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value,
                    others: Sequence[str] = ()) -> pd.DataFrame:
    """One row per job and link-using estimator: the job's meta columns, its :func:`settings`, the estimator and
    its GRU design, the :data:`METRICS` statistics (``<metric>_mean`` ...) and the :data:`LINK_MEANS`."""
    rows = []
    for meta, run in entries:
        comparison, where = run.comparison(), settings(run, value, others)
        for est in run.estimators:
            if est in LINK_FREE:
                continue
            design = (run.predictor_design or "") if est in GRU_ESTIMATORS else ""
            row: dict[str, object] = {"job": meta.get("job"), **where, "estimator": est, "design": design}
            for m in METRICS:
                row |= tables.stats_columns(m, (comparison.get(est) or {}).get(m))
            rows.append(row | _link_means(run.summary, est))
    return pd.DataFrame(rows)


def _missing(v: object) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def _counts_as_int(frame: pd.DataFrame) -> pd.DataFrame:
    """Episode counts stay integers in the CSV, with an empty cell where missing."""
    return frame.astype({c: "Int64" for c in frame.columns if c.endswith(("_n", "_n_nan"))})


def unique_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (settings, estimator, design): the first job's where several ran the same (e.g. kf beside
    gru_kf in one sweep and beside hybrid in another)."""
    return frame.drop_duplicates([*GROUP, "spacing_m"], keep="first").reset_index(drop=True)


def _stats(row: Mapping, metric: str) -> EpisodeStats | None:
    if _missing(row.get(f"{metric}_n")):
        return None
    return EpisodeStats(row[f"{metric}_mean"], (row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]),
                        row[f"{metric}_worst"], int(row[f"{metric}_n"]), int(row[f"{metric}_n_nan"]))


def _above(s: EpisodeStats | None, bound: float) -> bool:
    """The whole 95 % interval lies above ``bound`` (False without a statistic)."""
    return s is not None and s.n > 0 and math.isfinite(s.ci95[0]) and s.ci95[0] > bound


def break_reasons(row: Mapping, fraction: float = BREAK_FRACTION, loss_limit: float = LOSS_LIMIT) -> list[str]:
    """Why the estimator of ``row`` (one spacing) has broken there (empty: it holds), by the module's rule."""
    bound, out = fraction * float(row["spacing_m"]), []
    for m in ("estimate_rmse_m", "max_position_error_m"):
        s = _stats(row, m)
        if _above(s, bound):
            out.append(f"{SHORT[m]} {fmt_stats(s)} m > {fmt(bound)} m")
    s = _stats(row, "realised_loss_rate")
    if _above(s, loss_limit):
        out.append(f"realised loss {fmt_stats(s)} > {fmt(loss_limit)}")
    return out


def breaks(frame: pd.DataFrame, fraction: float = BREAK_FRACTION, factor: float = DEGRADE_FACTOR,
           loss_limit: float = LOSS_LIMIT) -> pd.DataFrame:
    """Per :data:`GROUP` of :func:`estimator_frame`'s (unique) rows: the swept spacings, the first where it
    breaks (NaN: at none) and why, the first where it degrades (NaN: at none) and its RMSE ratio there to the
    smallest spacing's (means)."""
    out = []
    for _, g in unique_rows(frame).groupby(GROUP, sort=False):
        g = g.sort_values("spacing_m")
        rows = g.to_dict("records")
        first = rows[0]
        row: dict[str, object] = {k: first[k] for k in GROUP}
        row["spacings_m"] = " ".join(f"{r['spacing_m']:g}" for r in rows)
        row |= {"breaks_at_m": math.nan, "breaks_why": "", "degrades_at_m": math.nan, "degrade_ratio": math.nan}
        for r in rows:
            why = break_reasons(r, fraction, loss_limit)
            if why:
                row |= {"breaks_at_m": r["spacing_m"], "breaks_why": "; ".join(why)}
                break
        ref = _stats(first, "estimate_rmse_m")
        for r in rows[1:]:
            s = _stats(r, "estimate_rmse_m")
            if ref is not None and ref.n and _above(s, factor * ref.ci95[1]):
                ratio = s.mean / ref.mean if ref.mean > 0 else math.inf
                row |= {"degrades_at_m": r["spacing_m"], "degrade_ratio": ratio}
                break
        out.append(row)
    out.sort(key=lambda r: (r["kind"], r["leader"], r["modem"],
                            *_order(((r["estimator"], r["design"], r["variant"], r["compensation"]), None))))
    return pd.DataFrame(out, columns=[*GROUP, "spacings_m", "breaks_at_m", "breaks_why", "degrades_at_m",
                                      "degrade_ratio"])


def learned_frame(entries: Sequence[tuple[Mapping[str, object], Run]], value: Value,
                  others: Sequence[str] = ()) -> pd.DataFrame:
    """Per job and GRU estimator in a job that ran kf: the paired difference estimator - kf of the
    leader-estimate RMSE and the follower max error (``diff_<metric>_*``), kf's means, the realised loss."""
    rows = []
    for meta, run in entries:
        paired, comparison = run.paired(), run.comparison()
        if REFERENCE not in run.estimators:
            continue
        ref = comparison.get(REFERENCE) or {}
        for est in (e for e in run.estimators if e in GRU_ESTIMATORS):
            row: dict[str, object] = {"job": meta.get("job"), **settings(run, value, others), "estimator": est,
                                      "design": run.predictor_design or ""}
            for m in ("estimate_rmse_m", "max_position_error_m"):
                row |= tables.stats_columns(f"diff_{m}", (paired.get(est) or {}).get(m))
                row[f"kf_{m}_mean"] = ref[m].mean if ref.get(m) is not None else math.nan
            loss = (comparison.get(est) or {}).get("realised_loss_rate")
            row["realised_loss_rate_mean"] = loss.mean if loss is not None else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _on(comp: object) -> str:
    return "on" if bool(comp) else "off"


def _name(row: Mapping) -> str:
    return tables.estimator_cell(row)


def _order(item: tuple) -> tuple:
    """Rows in the order of :data:`ESTIMATORS`, then design and variant, compensation on before off."""
    (est, design, variant, comp), _ = item
    return (ESTIMATORS.index(est) if est in ESTIMATORS else len(ESTIMATORS), est, design, variant, not comp)


def _reference(g: pd.DataFrame) -> pd.Series:
    """The row whose link statistics stand for a (kind, modem, spacing): kf with compensation, else the first
    link-using estimator with compensation, else the first."""
    for pick in (g[(g["estimator"] == REFERENCE) & g["compensation"]], g[g["compensation"]], g):
        if not pick.empty:
            return pick.iloc[0]
    raise ValueError("empty group")


def link_table(frame: pd.DataFrame) -> tables.Table:
    """Per (kind, modem, spacing): realised loss, mean delay, mean and peak AoI (and SNR, range) of the
    :func:`_reference` row (Markdown only; every row is in ``link_sweep.csv``)."""
    keys = ["kind", "leader", "modem", "variant", "spacing_m"]
    picked = [(_reference(g), g) for _, g in frame.groupby(keys, sort=False)]
    rows = pd.DataFrame([ref.to_dict() | {"of": f"{ref['estimator']}, compensation {_on(ref['compensation'])}"}
                         for ref, _ in picked])
    rows = rows.sort_values(["kind", "modem", "variant", "spacing_m"], kind="stable").reset_index(drop=True)
    def number(c: str) -> tables.Cell:
        return lambda r: fmt(r[c])
    return tables.Table(None, rows, [
        ("kind", tables.text("kind")), ("modem", tables.text("modem")), *_variant_column(rows),
        ("spacing [m]", lambda r: f"{r['spacing_m']:g}"),
        ("realised loss", tables.stats_cell("realised_loss_rate")), ("mean delay [s]", number("delay_mean_s")),
        ("mean AoI [s]", tables.stats_cell("aoi_mean_s")), ("mean peak AoI [s]", tables.stats_cell("aoi_peak_s")),
        ("mean SNR [dB]", number("snr_mean_db")), ("mean range [m]", number("range_mean_m")),
        ("from", tables.text("of"))])


def _variant_column(frame: pd.DataFrame) -> list[tuple[str, tables.Cell]]:
    """The ``variant`` column, where the sweep varies other keys too (none otherwise)."""
    return [("other settings", tables.text("variant"))] if (frame["variant"] != "").any() else []


def _verdict(at: float, spacings: str, extra: str = "") -> str:
    return f"never (≤ {spacings.split()[-1]} m)" if not math.isfinite(at) else f"{at:g} m{extra}"


def estimator_tables(frame: pd.DataFrame, verdicts: pd.DataFrame) -> list[tuple[str, tables.Table]]:
    """(heading, Markdown table) per scenario kind and modem: one row per estimator and compensation, the
    leader-estimate RMSE and follower max error at each spacing, where it breaks and degrades."""
    frame = unique_rows(frame)
    out = []
    for (kind, leader, modem), g in frame.groupby(["kind", "leader", "modem"], sort=False):
        spacings = sorted(g["spacing_m"].unique())
        rows = []
        for _, h in sorted(g.groupby(["estimator", "design", "variant", "compensation"], sort=False), key=_order):
            first = h.iloc[0]
            row = {"estimator": _name(first), "variant": first["variant"], "compensation": _on(first["compensation"])}
            for L in spacings:
                at = h[h["spacing_m"] == L]
                for m in ("estimate_rmse_m", "max_position_error_m"):
                    row[f"{m}@{L:g}"] = fmt_stats(_stats(at.iloc[0], m)) if not at.empty else "–"
            v = verdicts[(verdicts[GROUP] == pd.Series({k: first[k] for k in GROUP})).all(axis=1)]
            if not v.empty:
                b = v.iloc[0]
                row["breaks"] = _verdict(b["breaks_at_m"], b["spacings_m"],
                                         f": {b['breaks_why']}" if b["breaks_why"] else "")
                row["degrades"] = "– (one spacing)" if len(spacings) < 2 else _verdict(
                    b["degrades_at_m"], b["spacings_m"],
                    f" (× {fmt(b['degrade_ratio'])})" if math.isfinite(b["degrade_ratio"]) else "")
            rows.append(row)
        cols = [("estimator", tables.text("estimator")), *_variant_column(g),
                ("delay compensation", tables.text("compensation"))]
        for L in spacings:
            cols += [(f"estimate RMSE at {L:g} m", tables.text(f"estimate_rmse_m@{L:g}")),
                     (f"max error at {L:g} m", tables.text(f"max_position_error_m@{L:g}"))]
        cols += [("breaks at", tables.text("breaks")), ("degrades at", tables.text("degrades"))]
        out.append((f"{kind} (leader: {leader}), {modem}", tables.Table(None, pd.DataFrame(rows), cols)))
    return out


def learned_table(learned: pd.DataFrame) -> tables.Table:
    """The paired differences of :func:`learned_frame`, each also in % of kf's mean (Markdown only)."""
    def diff(m: str) -> tables.Cell:
        def cell(r: Mapping) -> str:
            text = tables.stats_cell(f"diff_{m}")(r)
            ref = r[f"kf_{m}_mean"]
            if text != "–" and math.isfinite(ref) and ref > 0:
                text += f" ({100 * r[f'diff_{m}_mean'] / ref:+.1f} %)"
            return text
        return cell

    frame = learned.sort_values(["kind", "modem", "variant", "estimator", "compensation", "spacing_m"], kind="stable")
    return tables.Table(None, frame.reset_index(drop=True), [
        ("kind", tables.text("kind")), ("modem", tables.text("modem")), *_variant_column(frame), ("estimator", _name),
        ("delay compensation", lambda r: _on(r["compensation"])), ("spacing [m]", lambda r: f"{r['spacing_m']:g}"),
        ("realised loss", lambda r: fmt(r["realised_loss_rate_mean"])),
        ("kf estimate RMSE [m]", lambda r: fmt(r["kf_estimate_rmse_m_mean"])),
        ("estimate RMSE − kf [m]", diff("estimate_rmse_m")), ("max error − kf [m]", diff("max_position_error_m"))])


def plots(frame: pd.DataFrame) -> list[Plot]:
    """The leader-estimate RMSE and the follower max error against the spacing, per scenario kind swept over
    more than one spacing: one panel per modem, one line per estimator, solid with delay compensation, dashed
    without, band = 95 % interval."""
    frame = unique_rows(frame)
    out = []
    for (kind, leader), g in frame.groupby(["kind", "leader"], sort=False):
        if g["spacing_m"].nunique() < 2:
            continue
        for m in ("estimate_rmse_m", "max_position_error_m"):
            panels = []
            for modem, h in g.groupby("modem", sort=False):
                lines = []
                for _, line in h.groupby(["estimator", "design", "variant", "compensation"], sort=False):
                    line = line.sort_values("spacing_m")
                    first = line.iloc[0]
                    label = ", ".join(x for x in (_name(first), first["variant"]) if x)
                    lines.append((f"{label}, compensation {_on(first['compensation'])}", first["estimator"],
                                  0 if first["compensation"] else 1, line["spacing_m"].to_numpy(float),
                                  *(line[f"{m}_{f}"].to_numpy(float) for f in ("mean", "ci_low", "ci_high"))))
                panels.append((str(modem), lines))
            title = f"{METRICS[m]} against formation.distance, {kind} (leader: {leader})"
            out.append(Plot(f"link_{m}_{kind}", figures.sweep_metric,
                            {"panels": panels, "x_label": "formation.distance L [m]", "y_label": METRICS[m],
                             "title": title, "x_ticks": None},
                            f"{title}: mean over episodes of the worst follower, one panel per modem, solid with "
                            f"delay compensation, dashed without, band = 95 % interval."))
    return out


def rule_text() -> str:
    return (f"The rule (computed from the runs; `uuvgrukf/report/link_sweep.py`): an estimator **breaks** at the "
            f"first spacing L where the whole 95 % interval of its leader-estimate RMSE or of its follower max "
            f"error lies above {fmt(BREAK_FRACTION)} × L (the formation is distorted by more than "
            f"{100 * BREAK_FRACTION:g} % of its size), or the interval of its realised loss above "
            f"{fmt(LOSS_LIMIT)}; it **degrades** at the first spacing above the smallest where the interval of "
            f"its leader-estimate RMSE lies above {fmt(DEGRADE_FACTOR)} × the upper end of its interval at the "
            f"smallest spacing (× the ratio of the means). Per scenario kind, modem and delay compensation; "
            f"mean [95 % interval] over episodes of the worst follower.")


def write(doc: Doc, outs: ReportDir, entries: Sequence[tuple[Mapping[str, object], Run]], value: Value,
          others: Sequence[str] = (), level: int = 2) -> None:
    """The section: the link per modem and spacing, where each estimator breaks, learned prediction against kf,
    the figures (heading ``level``)."""
    frame = estimator_frame(entries, value, others)
    if frame.empty:
        return
    verdicts = breaks(frame)
    learned = learned_frame(entries, value, others)
    outs.table(tables.Table("link_sweep", _counts_as_int(frame), []))
    outs.table(tables.Table("link_breaks", verdicts, []))
    doc.h(level, "Where each estimator breaks on the link")
    doc.p("The link per modem and spacing (realised loss, AoI: mean [95 % interval] over episodes; mean delay "
          "from stamp to decode, SNR and range at transmit time: means over the run's packets and followers):")
    doc.table(link_table(frame))
    doc.p(rule_text())
    for heading, table in estimator_tables(frame, verdicts):
        doc.p(f"**{heading}**")
        doc.table(table)
    if not learned.empty:
        outs.table(tables.Table("link_learned", _counts_as_int(learned), []))
        doc.p(f"Learned prediction against {REFERENCE}: per episode the estimator's value minus {REFERENCE}'s in "
              f"the same job (same plans, same packets), mean [95 % interval], and in % of {REFERENCE}'s mean "
              f"(negative: the learned estimator is better):")
        doc.table(learned_table(learned))
    for plot in plots(frame):
        doc.img(outs.figure(plot), plot.caption)

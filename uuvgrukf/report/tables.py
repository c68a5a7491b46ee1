"""The report's tables, each built once: a frame for ``tables/<name>.csv`` and the Markdown view of its rows.

CSV columns of a statistic ``<prefix>``: ``_mean, _ci_low, _ci_high, _n, _n_nan, _worst`` (empty where the
statistic does not apply, e.g. ideal's loss rate: ideal never uses the link).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import pandas as pd

from uuvgrukf.analysis.estimate import AGE_BINS, age_label
from uuvgrukf.analysis.metrics import QUANTITIES
from uuvgrukf.analysis.stats import COMPARISON, LINK_FREE, PAIRED, REFERENCE, EpisodeStats
from uuvgrukf.config import GRU_ESTIMATORS
from uuvgrukf.report.claims import TRAINING, ClaimResult
from uuvgrukf.report.document import fmt, fmt_stats

Cell = Callable[[Mapping], str]  # one Markdown cell from one row of a table's frame
STAT_FIELDS = ("mean", "ci_low", "ci_high", "n", "n_nan", "worst")
PAPER_TRAINING = "5 epochs, clip 1, lr 0.001, ×0.1 every 2 epochs, batch 16"


@dataclass(frozen=True)
class Table:
    """One table from one source: ``frame`` goes to ``tables/<name>.csv`` as is (no CSV when ``name`` is None);
    ``columns`` (Markdown header, cell) render its rows for the document."""

    name: str | None
    frame: pd.DataFrame
    columns: Sequence[tuple[str, Cell]]

    def headers(self) -> list[str]:
        return [h for h, _ in self.columns]

    def markdown_rows(self) -> list[list[str]]:
        return [[cell(row) for _, cell in self.columns] for row in self.frame.to_dict("records")]


def text(column: str) -> Cell:
    return lambda row: "" if _missing(row[column]) else str(row[column])


def _missing(v: object) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def estimator_cell(row: Mapping) -> str:
    """The estimator, named with its design where that is not the paper's (the row's ``design``)."""
    return f"{row['estimator']} (residual design)" if row.get("design") == "residual" else str(row["estimator"])


def with_design(frame: pd.DataFrame, design: str | None) -> pd.DataFrame:
    """``frame`` with a ``design`` column after ``estimator``: the run's GRU design (``next``, the paper's, or
    ``residual``) on the rows of the GRU estimators, empty on the others."""
    out = frame.copy()
    out.insert(int(out.columns.get_loc("estimator")) + 1, "design",
               pd.array([design if design and e in GRU_ESTIMATORS else pd.NA for e in out["estimator"]],
                        dtype="string"))
    return out


def stats_columns(prefix: str, s: EpisodeStats | None) -> dict[str, object]:
    if s is None:
        return {f"{prefix}_{f}": pd.NA if f in ("n", "n_nan") else math.nan for f in STAT_FIELDS}
    values = (s.mean, s.ci95[0], s.ci95[1], s.n, s.n_nan, s.worst)
    return {f"{prefix}_{f}": v for f, v in zip(STAT_FIELDS, values, strict=True)}


def stats_cell(prefix: str) -> Cell:
    """The Markdown cell of the statistic that :func:`stats_columns` stored under ``prefix``."""
    def cell(row: Mapping) -> str:
        if _missing(row[f"{prefix}_n"]):
            return "–"
        return fmt_stats(EpisodeStats(row[f"{prefix}_mean"], (row[f"{prefix}_ci_low"], row[f"{prefix}_ci_high"]),
                                      row[f"{prefix}_worst"], int(row[f"{prefix}_n"]), int(row[f"{prefix}_n_nan"])))
    return cell


def _counts_as_int(frame: pd.DataFrame) -> pd.DataFrame:
    """Integer counts stay integers in the CSV (``2``, not ``2.0``), with an empty cell where missing."""
    counts = [c for c in frame.columns if c.endswith(("_n", "_n_nan"))]
    return frame.astype({c: "Int64" for c in counts})


def with_columns(frame: pd.DataFrame, values: Mapping[str, object]) -> pd.DataFrame:
    """``frame`` with the constant columns ``values`` in front (e.g. the job a sweep row comes from)."""
    front = pd.DataFrame({k: [v] * len(frame) for k, v in values.items()}, index=frame.index)
    return pd.concat([front, frame], axis=1)


GROUPS = {"formation": "Formation", "estimate": "Leader estimate",
          "phases": "Steady and manoeuvring phases (manoeuvring, per follower: a commanded rate changed within the "
                    "last broadcast period or since the follower's last received packet)"}


def group_cells(group: str) -> list[tuple[str, Cell]]:
    return [(c.title, stats_cell(c.name)) for c in COMPARISON if c.group == group]


def comparison_frame(table: Mapping[str, Mapping[str, EpisodeStats | None]]) -> pd.DataFrame:
    """One row per estimator, the :data:`stats.COMPARISON` columns (from summary.json's ``comparison``; a
    column the run did not record is empty)."""
    rows = [{"estimator": est} | {k: v for c in COMPARISON
                                  for k, v in stats_columns(c.name, (cols or {}).get(c.name)).items()}
            for est, cols in table.items()]
    return _counts_as_int(pd.DataFrame(rows))


def grouped(name: str, frame: pd.DataFrame, front: Sequence[tuple[str, Cell]]) -> list[tuple[str, Table]]:
    """(group title, table) per :data:`GROUPS`, all on ``frame``: the first is ``tables/<name>.csv`` (every
    column), the others only render their group's columns."""
    return [(title, Table(name if i == 0 else None, frame, [*front, *group_cells(group)]))
            for i, (group, title) in enumerate(GROUPS.items())]


def comparison_tables(table: Mapping[str, Mapping[str, EpisodeStats | None]], design: str | None = None
                      ) -> list[tuple[str, Table]]:
    """The comparison of one run (``design``: its GRU design, :func:`with_design`)."""
    return grouped("comparison", with_design(comparison_frame(table), design), [("estimator", estimator_cell)])


PAIRED_LABELS = {"max_position_error_m": "max position error [m]", "position_rmse_m": "position RMSE [m]",
                 "estimate_rmse_m": "estimate RMSE [m]", "estimate_max_m": "estimate max [m]",
                 "estimate_before_packet_mean_m": "before a packet, mean [m]",
                 "estimate_before_packet_max_m": "before a packet, max [m]"}  # short headers of PAIRED


def paired_frame(comparison: Mapping[str, Mapping[str, EpisodeStats | None]],
                 paired: Mapping[str, Mapping[str, EpisodeStats]]) -> pd.DataFrame:
    """Per estimator, each :data:`stats.PAIRED` metric (``<name>_*``) and its paired difference against kf
    (``diff_<name>_*``; empty for kf itself and where the run has no kf)."""
    rows = []
    for est, cols in comparison.items():
        row: dict[str, object] = {"estimator": est}
        for name in PAIRED:
            row |= stats_columns(name, (cols or {}).get(name))
            row |= stats_columns(f"diff_{name}", (paired.get(est) or {}).get(name))
        rows.append(row)
    return _counts_as_int(pd.DataFrame(rows))


def paired_cells() -> list[tuple[str, Cell]]:
    cells: list[tuple[str, Cell]] = []
    for name in PAIRED:
        label = PAIRED_LABELS.get(name, name)
        cells += [(label, stats_cell(name)), (f"− {REFERENCE}", stats_cell(f"diff_{name}"))]
    return cells


def age_frame(by_age: Mapping) -> pd.DataFrame:
    """Per estimator that uses the link, the pooled leader-estimate RMSE, steps and episodes per age bin."""
    rows = []
    for est, cells in (by_age.get("estimators") or {}).items():
        if cells is None:
            continue
        row: dict[str, object] = {"estimator": est}
        for name, _, _ in AGE_BINS:
            c = cells.get(name) or {}
            row |= {f"age_{name}_rmse_m": c.get("rmse_m", math.nan), f"age_{name}_steps": c.get("steps", 0),
                    f"age_{name}_episodes": c.get("episodes", 0)}
        rows.append(row)
    return pd.DataFrame(rows)


def age_cells() -> list[tuple[str, Cell]]:
    def cell(name: str) -> Cell:
        return lambda row: ("–" if not row[f"age_{name}_steps"]
                            else f"{fmt(row[f'age_{name}_rmse_m'])} ({int(row[f'age_{name}_steps'])})")
    return [(age_label(name), cell(name)) for name, _, _ in AGE_BINS]


# the model card's validation position RMSE per horizon, of these
VALIDATION = ("gru", "gru_calibrated", "kinematic", "hold")


def residual_frame(summary: Mapping, card: Mapping | None) -> pd.DataFrame:
    """Per horizon h_j of the residual design: gru_kf's gain (the calibrated slope, or Q_j / (Q_j + R_j) under
    predictor.gain=qr), R_j and Q_j per quantity (as the run used them: summary.json, else the model card) and the
    card's validation position RMSE [m] of the GRU (whole residual, and scaled by the calibrated gain), the
    kinematic prediction and holding the packet (empty without a card)."""
    src = summary if summary.get("gains") is not None else (card or {})
    val = ((card or {}).get("validation_position_rmse_m") or {}).get("all") or {}
    def at(values: object, j: int) -> object:  # the j-th entry, None where missing
        return values[j] if isinstance(values, list) and j < len(values) else None

    rows = []
    for j, h in enumerate(src.get("horizons_s") or []):
        row: dict[str, object] = {"horizon_s": h}
        for name, key in (("gain", "gains"), ("R", "R_per_horizon"), ("Q", "Q_per_horizon")):
            row |= {f"{name}_{q}": at(at(src.get(key), j), i) for i, q in enumerate(QUANTITIES)}
        row |= {f"validation_rmse_{w}_m": at(val.get(w), j) for w in VALIDATION}
        rows.append(row)
    return pd.DataFrame(rows, dtype=float)


def residual_table(summary: Mapping, card: Mapping | None) -> Table:
    """``tables/residual_design.csv``: :func:`residual_frame`; the document shows the gains and validation RMSE."""
    def number(column: str) -> Cell:
        return lambda row: fmt(row[column])

    return Table("residual_design", residual_frame(summary, card), [
        ("horizon [s]", number("horizon_s")), *((f"gain {q}", number(f"gain_{q}")) for q in QUANTITIES),
        *((f"validation RMSE {w} [m]", number(f"validation_rmse_{w}_m")) for w in VALIDATION)])


LINK_COLUMNS = ("loss_rate", "delay_mean_s", "dropped", "aoi_mean_s", "aoi_peak_s", "snr_mean_db", "range_mean_m")
AoIClosedForm = Callable[[float], tuple[float, float]]  # realised loss p -> (mean AoI, mean peak AoI) [s]


def link_frame(summary: Mapping, closed: AoIClosedForm | None = None,
               estimators: Sequence[str] | None = None) -> pd.DataFrame:
    """summary.json's ``"link"``, one row per estimator that uses the link (of ``estimators``, default all) and
    follower: :data:`LINK_COLUMNS`, and ``aoi_mean_closed_s``, ``aoi_peak_closed_s`` from ``closed`` at the row's
    realised loss rate (empty when ``closed`` is None: the loss is not i.i.d.)."""
    rows = []
    for est, by in (summary.get("link") or {}).items():
        if est in LINK_FREE or (estimators is not None and est not in estimators):
            continue
        for f, vals in by.items():
            row = {"estimator": est, "follower": f, **{c: vals.get(c) for c in LINK_COLUMNS}}
            p = _number(vals.get("loss_rate"))
            mean, peak = closed(p) if closed is not None and p is not None and p < 1 else (None, None)
            rows.append(row | {"aoi_mean_closed_s": mean, "aoi_peak_closed_s": peak})
    names = ["estimator", "follower", *LINK_COLUMNS, "aoi_mean_closed_s", "aoi_peak_closed_s"]
    frame = pd.DataFrame(rows, columns=names)
    floats = [c for c in names[2:] if c != "dropped"]
    return frame.astype({c: float for c in floats} | {"dropped": "Int64"})


def _number(v: object) -> float | None:
    return None if _missing(v) else float(v)


def link_table(summary: Mapping, closed: AoIClosedForm | None = None,
               estimators: Sequence[str] | None = None) -> Table:
    """``tables/link.csv``: :func:`link_frame`; the document shows the closed forms only where there are some and
    the SNR and range only for channel=acoustic (null otherwise)."""
    frame = link_frame(summary, closed, estimators)

    def number(column: str) -> Cell:
        return lambda row: fmt(row[column])

    columns: list[tuple[str, Cell]] = [
        ("estimator", text("estimator")), ("follower", text("follower")),
        ("realised loss rate", number("loss_rate")), ("mean delay [s]", number("delay_mean_s")),
        ("dropped", text("dropped")), ("mean AoI [s]", number("aoi_mean_s"))]
    if closed is not None:
        columns.append(("closed form [s]", number("aoi_mean_closed_s")))
    columns.append(("mean peak AoI [s]", number("aoi_peak_s")))
    if closed is not None:
        columns.append(("closed form [s]", number("aoi_peak_closed_s")))
    if frame["snr_mean_db"].notna().any():
        columns += [("mean packet SNR [dB]", number("snr_mean_db")),
                    ("mean range at transmit time [m]", number("range_mean_m"))]
    return Table("link", frame, columns)


def paper_text(r: ClaimResult) -> str:
    c = r.claim
    if c is TRAINING:
        return PAPER_TRAINING
    if c.relation == "paired":
        return f"{c.estimator} < {c.other} (qualitative)"
    return f"{c.relation} {fmt(c.value)} {c.unit}".replace("≈ ", "")


def value_text(r: ClaimResult) -> str:
    if r.settings is not None:
        g = r.settings
        return (f"epochs {g['epochs']}, clip {g['clip']}, lr {g['lr']}, ×{g['lr_gamma']} every {g['lr_step']} "
                f"epochs, batch {g['batch_size']}")
    if r.claim.relation == "paired" and r.stat is not None:
        return f"ratio {r.claim.estimator}/{r.claim.other} {fmt_stats(r.stat)}"
    return fmt_stats(r.stat)


def claims_frame(results: Sequence[ClaimResult]) -> pd.DataFrame:
    rows = []
    for r in results:
        s = r.stat
        rows.append({
            "row": r.claim.row, "claim": r.claim.claim, "paper": paper_text(r), "relation": r.claim.relation,
            "paper_value": r.claim.value, "unit": r.claim.unit,
            "estimator": "" if r.claim is TRAINING else r.claim.estimator, "metric": r.how,
            "mean": s.mean if s else math.nan, "ci_low": s.ci95[0] if s else math.nan,
            "ci_high": s.ci95[1] if s else math.nan, "worst_episode": s.worst if s else math.nan,
            "n": s.n if s else 0, "n_total": s.n_total if s else 0,
            "value": value_text(r), "verdict": r.verdict, "note": r.note,
        })
    return pd.DataFrame(rows)


def claims_table(results: Sequence[ClaimResult]) -> Table:
    def worst(row: Mapping) -> str:
        return "–" if row["relation"] == "paired" else fmt(row["worst_episode"])

    return Table("claims", claims_frame(results), [
        ("#", text("row")), ("claim", text("claim")), ("paper", text("paper")),
        ("this run: mean [95 % CI]", text("value")), ("worst episode", worst),
        ("estimator · metric", text("metric")), ("verdict", lambda row: f"**{row['verdict']}**"),
        ("note", text("note")),
    ])

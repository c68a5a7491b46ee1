"""``uuvgrukf report``: paper claims, estimator comparison, figures and sweeps (DESIGN §1, §10; MATH §10).

Input is evaluate output (DESIGN §8). One run directory (``summary.json`` in it) gives the full report: the
paper-claims table (MATH §10 rows with a number), the estimator comparison, Figs. 8-11 and the leader estimate.
A sweep directory (jobs below it, each with ``summary.json`` or a failed job's ``error.json``) gives the
comparison per job and each main metric against the swept parameter. Several directories on the command line
are reported together as one sweep (each directory a run or a sweep), into the first one's ``report/``.

Every number comes from ``metrics.parquet`` through the same reductions as evaluate's summary (per episode the
worst follower; over episodes the mean and :func:`metrics.interval95`); the timeseries is read only for the
figures. Output: ``report.md``, ``report.html`` (figures embedded), ``figures/*.png``, ``tables/*.csv``,
each written atomically.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from uuvgrukf import __version__
from uuvgrukf.analysis import metrics as M
from uuvgrukf.config import ESTIMATORS, GRU_ESTIMATORS
from uuvgrukf.errors import UserError
from uuvgrukf.io import write_atomic, write_text_atomic
from uuvgrukf.kernels.kinematics import wrap_angle
from uuvgrukf.report import figures
from uuvgrukf.schema import METRIC_COLUMNS, RUN_KIND, RUN_SCHEMA_VERSION, TIMESERIES_COLUMNS
from uuvgrukf.state import GROUP_OF, STATE

log = logging.getLogger("uuvgrukf")

POSITION = ("x", "y", "z")
REL_TOL = 0.30  # a measured time or size "agrees" with the paper's value within +-30 % (MATH §10 loose tests)
DEFAULT_SWEEP_KEY = "channel.loss_rate"
PAPER_TRAIN = {"epochs": 5, "clip": 1.0, "lr": 1e-3, "lr_gamma": 0.1, "lr_step": 2, "batch_size": 16}  # row 19


# ---------------------------------------------------------------------------------------------------------
# reading evaluate output


@dataclass(frozen=True)
class Run:
    """One evaluate run directory, checked."""

    path: Path
    summary: dict
    metrics: pd.DataFrame
    config: dict
    overrides: list[str]

    @property
    def estimators(self) -> list[str]:
        present = set(self.metrics["estimator"].unique())
        return [e for e in ESTIMATORS if e in present] + sorted(present - set(ESTIMATORS))


@dataclass(frozen=True)
class Failed:
    """A sweep job that wrote ``error.json`` instead of results."""

    path: Path
    job: str
    overrides: list[str]
    error: str


def _read_parquet(path: Path, required: Sequence[str], columns: Sequence[str] | None = None) -> pd.DataFrame:
    import pyarrow.parquet as pq

    if not path.is_file():
        raise UserError(f"{path.parent}: summary.json is there but {path.name} is missing (incomplete run?)")
    try:
        names = pq.read_schema(path).names
    except Exception as exc:  # pyarrow raises several types for a truncated or foreign file
        raise UserError(f"{path}: not a readable Parquet file (truncated or corrupt?): {exc}") from None
    missing = [c for c in required if c not in names]
    if missing:
        raise UserError(f"{path}: missing column {missing[0]!r} (written by another version of uuvgrukf?)")
    try:
        frame = pd.read_parquet(path, columns=list(columns) if columns else None)
    except Exception as exc:
        raise UserError(f"{path}: cannot read: {exc}") from None
    for c in ("estimator", "quantity"):
        if c in frame.columns:
            frame[c] = frame[c].astype(str)
    return frame


def _read_summary(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not a readable JSON file: {exc}") from None
    if not isinstance(data, dict) or data.get("kind") != RUN_KIND:
        kind = data.get("kind") if isinstance(data, dict) else None
        raise UserError(f"{path}: not a uuvgrukf evaluate summary (kind {kind!r}, expected {RUN_KIND!r})")
    if data.get("schema_version") != RUN_SCHEMA_VERSION:
        raise UserError(
            f"{path}: summary schema version {data.get('schema_version')!r} is not supported by uuvgrukf "
            f"{__version__} (expected {RUN_SCHEMA_VERSION}); re-run `uuvgrukf evaluate` with this version"
        )
    return data


def _read_config(run_dir: Path) -> dict:
    path = run_dir / "config.yaml"
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{run_dir}: summary.json is there but config.yaml is missing (incomplete run?)") from None
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"{path}: not a readable YAML file: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("metrics"), dict):
        raise UserError(f"{path}: not an evaluate config (no 'metrics' group)")
    return data


def _read_overrides(job_dir: Path) -> list[str]:
    try:
        data = yaml.safe_load((job_dir / ".hydra" / "overrides.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return []
    return [str(o) for o in data] if isinstance(data, list) else []


def load_run(path: Path) -> Run:
    summary = _read_summary(path / "summary.json")
    metrics = _read_parquet(path / "metrics.parquet", METRIC_COLUMNS)
    return Run(path, summary, metrics, _read_config(path), _read_overrides(path))


def _load_failed(path: Path, fallback_job: str) -> Failed:
    try:
        data = json.loads((path / "error.json").read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path / 'error.json'}: not a readable JSON file: {exc}") from None
    if not isinstance(data, dict) or "error" not in data:
        raise UserError(f"{path / 'error.json'}: not a uuvgrukf sweep-job error record")
    overrides = data.get("overrides") or _read_overrides(path)
    return Failed(path, str(data.get("job", fallback_job)), [str(o) for o in overrides], str(data["error"]))


def read_timeseries(run: Run) -> pd.DataFrame:
    """The first saved episode of the run's timeseries (empty when none was saved)."""
    import pyarrow.parquet as pq

    path = run.path / "timeseries.parquet"
    try:
        if path.is_file() and pq.read_metadata(path).num_rows == 0:  # evaluate.save_timeseries=0
            return pd.DataFrame()
    except Exception:  # unreadable: let _read_parquet say so
        pass
    frame = _read_parquet(path, TIMESERIES_COLUMNS, TIMESERIES_COLUMNS)
    if frame.empty:
        return frame
    first = frame["episode"].min()
    return frame[frame["episode"] == first].sort_values(["estimator", "vehicle", "t"], kind="stable")


def _job_sort_key(path: Path) -> tuple:
    return tuple((0, int(p), "") if p.isdigit() else (1, 0, p) for p in path.parts)


def discover(dirs: Sequence[Path]) -> list[Run | Failed]:
    """Every job in ``dirs``: a directory holding summary.json (a run) or error.json (a failed job)."""
    jobs: dict[Path, Run | Failed] = {}
    for d in dirs:
        d = Path(d)
        if not d.exists():
            raise UserError(f"{d}: no such directory")
        if not d.is_dir():
            raise UserError(f"{d}: not a directory (expected an evaluate run or sweep directory)")
        found = sorted({p.parent for name in ("summary.json", "error.json") for p in d.rglob(name)},
                       key=_job_sort_key)
        if not any((p / "summary.json").is_file() for p in found):
            if found:
                first = _load_failed(found[0], found[0].name)
                raise UserError(f"{d}: no evaluate results: all {len(found)} job(s) failed; job {first.job} "
                                f"({' '.join(first.overrides)}): {first.error}")
            n = sum(1 for p in d.rglob("*") if p.is_file())
            what = f"{n} other file(s)" if n else "it is empty"
            raise UserError(f"{d}: no evaluate results (no summary.json below it; {what}); "
                            "run `uuvgrukf evaluate` first")
        for p in found:
            key = p.resolve()
            if key in jobs:
                continue
            if (p / "summary.json").is_file():
                jobs[key] = load_run(p)
            else:
                jobs[key] = _load_failed(p, p.name)
    return list(jobs.values())


# ---------------------------------------------------------------------------------------------------------
# reductions: per episode the worst follower, over episodes mean and 95 % interval (as evaluate's summary)


def _nan_max(v: np.ndarray) -> float:
    """Max that propagates NaN (a follower that never settles makes the episode never settle)."""
    return float(np.max(v)) if v.size else math.nan


FOLLOWER_REDUCE: dict[str, Callable[[np.ndarray], float]] = {
    "max": _nan_max, "min": lambda v: float(np.min(v)), "mean": lambda v: float(np.mean(v)),
}


def episode_values(metrics: pd.DataFrame, estimator: str, metric: str, quantities: Sequence[str],
                   over_quantities: str = "max", over_followers: str = "max") -> pd.Series:
    """Per episode: combine ``quantities`` per follower (``max``, or ``norm`` = sqrt of the sum of squares,
    e.g. the 3-D position RMSE from the per-axis ones), then reduce over followers."""
    sub = metrics.loc[(metrics["estimator"] == estimator) & metrics["quantity"].isin(quantities),
                      ["episode", "vehicle", "quantity", metric]]
    if sub.empty:
        return pd.Series(dtype=float)
    wide = sub.pivot(index=["episode", "vehicle"], columns="quantity", values=metric)
    a = wide.reindex(columns=list(quantities)).to_numpy(float)
    per_vehicle = a.max(1) if over_quantities == "max" else np.sqrt((a**2).sum(1))
    reduce = FOLLOWER_REDUCE[over_followers]
    s = pd.Series(per_vehicle, index=wide.index.get_level_values("episode"))
    return s.groupby(level=0).agg(lambda v: reduce(v.to_numpy()))


@dataclass(frozen=True)
class Stat:
    mean: float
    lo: float
    hi: float
    n: int  # finite values
    n_total: int
    worst: float  # max over episodes (NaN if any is NaN)

    @classmethod
    def of(cls, values: pd.Series | np.ndarray) -> Stat:
        v = np.asarray(values, float)
        mean, lo, hi, n = M.interval95(v)
        return cls(mean, lo, hi, n, int(v.size), _nan_max(v))

    def text(self) -> str:
        if self.n_total == 0:
            return "–"
        if self.n == 0:
            return "never (all episodes)"
        s = _fmt(self.mean) if self.n == 1 else f"{_fmt(self.mean)} [{_fmt(self.lo)}, {_fmt(self.hi)}]"
        if self.n < self.n_total:
            s += f" ({self.n_total - self.n} of {self.n_total} never)"
        return s


def _fmt(v: float) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    return f"{v:.3g}"


# ---------------------------------------------------------------------------------------------------------
# the estimator comparison (DESIGN §8: one row per estimator)


@dataclass(frozen=True)
class Column:
    name: str  # CSV name
    title: str  # Markdown header
    metric: str
    quantities: tuple[str, ...]
    over_quantities: str = "max"
    over_followers: str = "max"


COMPARISON = (
    Column("max_position_error_m", "max abs position error after t0 [m]", "max_abs_after", POSITION),
    Column("position_rmse_m", "position RMSE (3-D) after t0 [m]", "rmse", POSITION, "norm"),
    Column("settle_time_position_s", "settling time, position [s]", "settle_time_s", POSITION),
    Column("position_jitter_max_m", "position jitter max [m/step]", "jitter_max", POSITION),
    Column("position_jitter_rms_m", "position jitter RMS (3-D) [m/step]", "jitter_rms", POSITION, "norm"),
    Column("min_separation_m", "min separation [m]", "min_separation_m", ("x",), "max", "min"),
    Column("realised_loss_rate", "realised loss rate", "realised_loss_rate", ("x",), "max", "mean"),
)
SWEEP_FIGURES = ("max_position_error_m", "position_rmse_m", "position_jitter_max_m", "settle_time_position_s")


def comparison(run: Run) -> dict[str, dict[str, Stat]]:
    return {
        est: {c.name: Stat.of(episode_values(run.metrics, est, c.metric, c.quantities, c.over_quantities,
                                             c.over_followers)) for c in COMPARISON}
        for est in run.estimators
    }


def comparison_frame(table: dict[str, dict[str, Stat]]) -> pd.DataFrame:
    rows = []
    for est, stats in table.items():
        row: dict = {"estimator": est}
        for c in COMPARISON:
            s = stats[c.name]
            row |= {f"{c.name}_mean": s.mean, f"{c.name}_ci_low": s.lo, f"{c.name}_ci_high": s.hi,
                    f"{c.name}_n": s.n}
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------------------
# the paper-claims table (MATH §10)


@dataclass(frozen=True)
class Claim:
    row: str
    claim: str
    relation: str  # "≈" value within REL_TOL, "<" / "≤" bound met by every episode, "paired" a < b per episode
    value: float | None
    unit: str
    estimator: str
    metric: str
    quantities: tuple[str, ...]
    figure: str
    other: str | None = None  # paired: the estimator that must be worse


CLAIMS = (
    Claim("1", "formation stabilises (ideal communication)", "≈", 46, "s", "ideal", "settle_time_s",
          POSITION, "8a-e"),
    Claim("2", "max abs position error, three axes, after stabilising", "<", 0.1, "m", "ideal",
          "max_abs_after", POSITION, "8a-c"),
    Claim("3", "pitch steady-state error", "<", 0.001, "rad", "ideal", "max_abs_after", ("theta",), "8d"),
    Claim("4", "max abs heading (yaw) error", "<", 0.03, "rad", "ideal", "max_abs_after", ("psi",), "8e"),
    Claim("5", "angular-velocity error convergence time", "≈", 36, "s", "ideal", "settle_time_s",
          ("theta_dot", "psi_dot"), "8i-j"),
    Claim("6", "max abs three-axis speed error", "<", 0.05, "m/s", "ideal", "max_abs_after",
          ("x_dot", "y_dot", "z_dot"), "8f-h"),
    Claim("9", "GRU-only: max position error (jitter at loss steps)", "≈", 13.8, "m", "gru",
          "max_abs_after", POSITION, "11a-e"),
    Claim("10", "GRU-KF: formation stabilises after", "≈", 28, "s", "gru_kf", "settle_time_s", POSITION,
          "11a-c"),
    Claim("11", "GRU-KF: max abs position error, three axes, after stabilising", "<", 0.4, "m", "gru_kf",
          "max_abs_after", POSITION, "11a-c"),
    Claim("12", "GRU-KF: pitch and heading errors converge after", "≈", 42, "s", "gru_kf", "settle_time_s",
          ("theta", "psi"), "11d-e"),
    Claim("13", "GRU-KF: max angle error", "≤", 0.02, "rad", "gru_kf", "max_abs_after", ("theta", "psi"),
          "11d-e"),
    Claim("14*", "GRU-only: sudden jitter in the velocity errors (proxy: GRU-KF velocity jitter max is "
          "lower)", "paired", None, "m/s per step", "gru_kf", "jitter_max", ("x_dot", "y_dot", "z_dot"),
          "11f-j", other="gru"),
    Claim("15", "GRU-KF: max abs longitudinal and transverse velocity errors", "<", 0.3, "m/s", "gru_kf",
          "max_abs_after", ("x_dot", "y_dot"), "11f-g"),
    Claim("16a", "GRU-KF: vertical-velocity error convergence", "≈", 37, "s", "gru_kf", "settle_time_s",
          ("z_dot",), "11h"),
    Claim("16b", "GRU-KF: max abs vertical-velocity error", "≤", 0.01, "m/s", "gru_kf", "max_abs_after",
          ("z_dot",), "11h"),
    Claim("17a", "GRU-KF: angular-velocity error convergence", "≈", 39, "s", "gru_kf", "settle_time_s",
          ("theta_dot", "psi_dot"), "11i-j"),
    Claim("17b", "GRU-KF: max abs angular-velocity error", "<", 0.01, "rad/s", "gru_kf", "max_abs_after",
          ("theta_dot", "psi_dot"), "11i-j"),
    Claim("18*", "GRU-KF: lower jitter than GRU-only (proxy: GRU-KF position jitter max is lower)", "paired",
          None, "m per step", "gru_kf", "jitter_max", POSITION, "11", other="gru"),
)


@dataclass(frozen=True)
class ClaimResult:
    claim: Claim
    stat: Stat | None
    verdict: str  # agree / disagree / not measured
    how: str  # estimator and metric used
    note: str = ""
    value_text: str | None = None  # overrides stat.text() (row 19, paired rows)

    @property
    def paper(self) -> str:
        c = self.claim
        if c.relation == "paired":
            return f"{c.estimator} < {c.other} (qualitative)"
        return f"{c.relation} {_fmt(c.value)} {c.unit}".replace("≈ ", "")


def _band(cfg_metrics: dict, estimator: str, quantity: str) -> str:
    kind = GROUP_OF[STATE.index(quantity)]
    if kind == "position":
        key = "band_position" if estimator == "ideal" else "band_position_loss"
        return f"{cfg_metrics.get(key)} m"
    key, unit = {"angle": ("band_angle", "rad"), "speed": ("band_speed", "m/s"), "rate": ("band_rate", "rad/s")}[kind]
    return f"{cfg_metrics.get(key)} {unit}"


def _how(c: Claim, cfg_metrics: dict) -> str:
    q = ", ".join(c.quantities)
    worst = "worst follower"
    if c.metric == "settle_time_s":
        band = _band(cfg_metrics, c.estimator, c.quantities[0])
        return f"{c.estimator} · settle_time_s, max over {q}, {worst} (band {band})"
    if c.relation == "paired":
        return f"{c.estimator} vs {c.other} · {c.metric}, max over {q}, {worst}, paired by episode"
    return f"{c.estimator} · {c.metric} (t ≥ {cfg_metrics.get('t0_s')} s), max over {q}, {worst}"


def evaluate_claim(c: Claim, run: Run) -> ClaimResult:
    cfg_m = run.config["metrics"]
    how = _how(c, cfg_m)
    needed = [c.estimator] + ([c.other] if c.other else [])
    missing = [e for e in needed if e not in run.estimators]
    if missing:
        return ClaimResult(c, None, "not measured", how, f"estimator {missing[0]} not in this run")
    values = episode_values(run.metrics, c.estimator, c.metric, c.quantities)
    if c.relation == "paired":
        other = episode_values(run.metrics, c.other, c.metric, c.quantities)
        a, b = values.align(other, join="inner")
        ratio = Stat.of(a / b)
        ok = bool(np.all(a.to_numpy() < b.to_numpy())) and len(a) > 0
        text = f"ratio {c.estimator}/{c.other} {ratio.text()}"
        note = f"{int((a < b).sum())} of {len(a)} episodes lower"
        return ClaimResult(c, ratio, "agree" if ok else "disagree", how, note, text)
    stat = Stat.of(values)
    if stat.n_total == 0:
        return ClaimResult(c, stat, "not measured", how, "no metric rows")
    if c.metric == "settle_time_s" and stat.n < stat.n_total:
        return ClaimResult(c, stat, "disagree", how,
                           f"never settles within the run in {stat.n_total - stat.n} of {stat.n_total} episodes")
    if stat.n < stat.n_total:
        return ClaimResult(c, stat, "not measured", how, "non-finite metric values")
    if c.relation == "≈":
        ok = abs(stat.mean - c.value) <= REL_TOL * c.value
        note = f"mean {100 * (stat.mean - c.value) / c.value:+.0f} % vs paper (tolerance ±{100 * REL_TOL:.0f} %)"
    else:  # a bound: every episode must meet it
        meets = (values < c.value) if c.relation == "<" else (values <= c.value)
        ok = bool(meets.all())
        note = "bound met by every episode" if ok else f"bound missed in {int((~meets).sum())} of {len(meets)} episodes"
    return ClaimResult(c, stat, "agree" if ok else "disagree", how, note)


def find_model_card(run: Run) -> tuple[dict | None, str]:
    """The model card beside ``paths.model`` (train writes ``<stem>.json``), resolved against the run
    directory and its parents (Hydra resolves relative paths against the start directory)."""
    model = (run.config.get("paths") or {}).get("model")
    if not model:
        return None, "config.yaml has no paths.model"
    model = Path(model)
    names = [model.with_suffix(".json"), Path(str(model) + ".json")]
    bases = [Path()] if model.is_absolute() else [run.path, *run.path.resolve().parents, Path.cwd()]
    for base in bases:
        for name in names:
            path = base / name
            if path.is_file():
                try:
                    card = json.loads(path.read_text())
                except (OSError, ValueError):
                    continue
                if isinstance(card, dict) and "train" in card:
                    return card, str(path)
    return None, f"model card {names[0]} not found beside the run or its parent directories"


def training_claim(card: dict | None, where: str, run: Run) -> ClaimResult:
    c = Claim("19", "GRU training settings", "=", None, "", "model card", "train", (), "§5.2 text")
    paper = ClaimResult(c, None, "not measured", f"model card ({where})" if card else "model card", where)
    if card is None:
        return paper
    train = card.get("train") or {}
    got = {k: train.get(k) for k in PAPER_TRAIN}
    diffs = [k for k, v in PAPER_TRAIN.items() if got[k] is None or not math.isclose(float(got[k]), v)]
    text = (f"epochs {got['epochs']}, clip {got['clip']}, lr {got['lr']}, ×{got['lr_gamma']} every "
            f"{got['lr_step']} epochs, batch {got['batch_size']}")
    notes = [f"differs: {', '.join(diffs)}"] if diffs else []
    if card.get("predictor") != run.config.get("predictor"):
        notes.append("the card's predictor config differs from this run's (retrained since?)")
    return ClaimResult(c, None, "disagree" if diffs else "agree", f"model card {where}", "; ".join(notes), text)


def claims(run: Run) -> list[ClaimResult]:
    card, where = find_model_card(run)
    return [evaluate_claim(c, run) for c in CLAIMS] + [training_claim(card, where, run)]


PAPER_TEXT = {"19": "5 epochs, clip 1, lr 0.001, ×0.1 every 2 epochs, batch 16"}


def claims_frame(results: Sequence[ClaimResult]) -> pd.DataFrame:
    rows = []
    for r in results:
        s = r.stat
        rows.append({
            "row": r.claim.row, "claim": r.claim.claim, "paper": PAPER_TEXT.get(r.claim.row, r.paper),
            "relation": r.claim.relation, "paper_value": r.claim.value, "unit": r.claim.unit,
            "estimator": r.claim.estimator if r.claim.row != "19" else "", "metric": r.how,
            "mean": s.mean if s else math.nan, "ci_low": s.lo if s else math.nan,
            "ci_high": s.hi if s else math.nan, "worst_episode": s.worst if s else math.nan,
            "n": s.n if s else 0, "n_total": s.n_total if s else 0,
            "value": r.value_text or (s.text() if s else "–"), "verdict": r.verdict, "note": r.note,
        })
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------------------
# a tiny document model rendered to both Markdown and HTML


@dataclass
class Doc:
    blocks: list[tuple]

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items: Sequence[str]) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, headers: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
        self.blocks.append(("table", list(headers), [list(r) for r in rows]))

    def img(self, rel: str, caption: str) -> None:
        self.blocks.append(("img", rel, caption))

    def markdown(self) -> str:
        out: list[str] = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "ul":
                out.append("\n".join(f"- {item}" for item in b[1]))
            elif b[0] == "table":
                cell = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
                lines = ["| " + " | ".join(cell(h) for h in b[1]) + " |", "|" + "---|" * len(b[1])]
                lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in b[2]]
                out.append("\n".join(lines))
            else:
                out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        return "\n\n".join(out) + "\n"

    def html(self, root: Path, title: str) -> str:
        def inline(s: str) -> str:
            s = html.escape(str(s))
            s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
            return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)

        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
               "table{border-collapse:collapse;font-size:13px;margin:1em 0}"
               "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}"
               "th{background:#eee}img{max-width:100%}figcaption{font-style:italic}</style></head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{inline(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{inline(b[1])}</p>")
            elif b[0] == "ul":
                out.append("<ul>" + "".join(f"<li>{inline(i)}</li>" for i in b[1]) + "</ul>")
            elif b[0] == "table":
                head = "".join(f"<th>{inline(h)}</th>" for h in b[1])
                body = "".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in b[2])
                out.append(f"<table><tr>{head}</tr>{body}</table>")
            else:
                data = base64.b64encode((root / b[1]).read_bytes()).decode()
                out.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(b[2])}'>"
                           f"<figcaption>{inline(b[2])}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


class Outputs:
    """The report directory: tracks what this report wrote, removes our stale files from an earlier one."""

    def __init__(self, root: Path):
        self.root = root
        self.written: set[str] = set()
        try:
            (root / "figures").mkdir(parents=True, exist_ok=True)
            (root / "tables").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create report directory {root}: {exc.strerror or exc}") from None

    def figure(self, name: str, draw: Callable[[Path], object]) -> str:
        rel = f"figures/{name}.png"
        draw(self.root / rel)
        self.written.add(rel)
        return rel

    def table(self, name: str, frame: pd.DataFrame) -> str:
        rel = f"tables/{name}.csv"
        write_atomic(self.root / rel, lambda p: frame.to_csv(p, index=False))
        self.written.add(rel)
        return rel

    def finish(self, doc: Doc, title: str) -> Path:
        for sub, ext in (("figures", ".png"), ("tables", ".csv")):
            for p in (self.root / sub).glob(f"*{ext}"):
                if f"{sub}/{p.name}" not in self.written:
                    p.unlink(missing_ok=True)
        write_text_atomic(self.root / "report.html", doc.html(self.root, title))
        return write_text_atomic(self.root / "report.md", doc.markdown())


# ---------------------------------------------------------------------------------------------------------
# the single-run report


def _uuv(vehicle: int) -> str:
    return f"UUV{vehicle + 1}"


def _rgru_text(card: dict | None, summary: dict | None = None) -> str:
    """R_gru as the run used it (summary.json), else as the model card stored it."""
    used = (summary or {}).get("r_gru")
    if used:
        values, source = used, "floored with this run's kalman.r_gru_floor; as used by the run"
    elif card is not None and card.get("r_gru"):
        values, source = card["r_gru"], "floored; from the model card"
    else:
        return "not known (no GRU estimator in the run and no model card found)"
    units = ["m²"] * 3 + ["rad²"] * 2 + ["(m/s)²"] * 3 + ["(rad/s)²"] * 2
    parts = [f"{q} {_fmt(v)} {u}" for q, v, u in zip(M.QUANTITIES, values, units, strict=False)]
    return "diag(" + ", ".join(parts) + f") ({source})"


def _channel_text(ch: dict) -> str:
    kind = ch.get("kind")
    if kind == "none":
        return "none (every broadcast received)"
    s = f"{kind}, loss rate {ch.get('loss_rate')} per packet and follower link"
    if kind == "gilbert_elliott":
        s += f", mean burst {ch.get('mean_burst')} packets"
    s += f", broadcast every {ch.get('broadcast_period_s')} s"
    if ch.get("noise"):
        s += f", positioning noise std {ch.get('noise')}"
    return s


def _deviations(run: Run) -> list[str]:
    """Where this run's scenario differs from the paper's §5 set-up (the claims are about that set-up)."""
    cfg, out = run.config, []
    dur = (cfg.get("scenario") or {}).get("duration_s")
    if dur is not None and abs(dur - 1500) > 1e-9:
        out.append(f"duration {dur} s (paper 1500 s)")
    ch = cfg.get("channel") or {}
    if ch.get("kind") != "bernoulli" or abs(float(ch.get("loss_rate", 0.1)) - 0.1) > 1e-12:
        out.append(f"channel {ch.get('kind')} at loss rate {ch.get('loss_rate')} (paper: Bernoulli 10 %)")
    if abs(float(ch.get("broadcast_period_s", 4.0)) - 4.0) > 1e-12:
        out.append(f"broadcast period {ch.get('broadcast_period_s')} s (paper 4 s)")
    if ch.get("noise"):
        out.append("positioning noise on the broadcast (paper: none stated)")
    t0 = cfg["metrics"].get("t0_s")
    if t0 is not None and abs(t0 - 100) > 1e-9:
        out.append(f"metrics after t0 = {t0} s (default 100 s)")
    return out


def _error_matrix(frame: pd.DataFrame) -> np.ndarray:
    return frame[[f"e_{q}" for q in M.QUANTITIES]].to_numpy(float)


def _figures(run: Run, outs: Outputs, doc: Doc) -> list[str]:
    """Figs. 8-11 and the leader estimate into ``doc``; returns what was skipped and why."""
    skipped: list[str] = []
    ts = read_timeseries(run)
    if ts.empty:
        return ["all figures: the run saved no timeseries (evaluate.save_timeseries=0)"]
    episode = int(ts["episode"].iloc[0])
    present = set(ts["estimator"].unique())
    by = {k: g for k, g in ts.groupby(["estimator", "vehicle"], sort=False)}
    vehicles = sorted(int(v) for v in ts["vehicle"].unique())
    followers = [v for v in vehicles if v > 0]
    loss = (run.config.get("channel") or {}).get("loss_rate")
    where = f"episode {episode}"

    def lost_times(est: str, v: int) -> np.ndarray:
        f = by[(est, v)]
        return f["t"].to_numpy()[f["broadcast"].to_numpy(bool) & ~f["received"].to_numpy(bool)]

    if "ideal" in present:
        curves = [(_uuv(v), by[("ideal", v)]["t"].to_numpy(), _error_matrix(by[("ideal", v)])) for v in followers]
        rel = outs.figure("fig8_ideal_errors", lambda p: figures.error_panels(
            p, curves, f"Fig. 8: follower errors under ideal communication ({where})"))
        doc.img(rel, f"Fig. 8: follower errors (actual − desired from the true leader), ideal communication, "
                     f"{', '.join(_uuv(v) for v in followers)} overlaid, {where}.")
        tracks = [(("leader " if v == 0 else "follower ") + _uuv(v), by[("ideal", v)]) for v in vehicles]
        rel = outs.figure("fig9_trajectories_2d", lambda p: figures.trajectories_2d(
            p, [(n, f["x"].to_numpy(), f["y"].to_numpy()) for n, f in tracks],
            f"Fig. 9: north-east trajectories, ideal communication ({where})"))
        doc.img(rel, f"Fig. 9: north-east trajectories of the leader and followers, ideal communication, {where}.")
        rel = outs.figure("fig10_trajectories_3d", lambda p: figures.trajectories_3d(
            p, [(n, f["x"].to_numpy(), f["y"].to_numpy(), f["z"].to_numpy()) for n, f in tracks],
            f"Fig. 10: 3-D trajectories, ideal communication ({where})"))
        doc.img(rel, f"Fig. 10: 3-D trajectories (depth axis inverted), ideal communication, {where}.")
    else:
        skipped.append("Figs. 8, 9 and 10: estimator ideal not in this run")

    if {"gru", "gru_kf"} <= present:
        names = {"gru": "GRU-only", "gru_kf": "GRU-KF"}
        for v in followers:
            curves = [(names[e], by[(e, v)]["t"].to_numpy(), _error_matrix(by[(e, v)])) for e in ("gru", "gru_kf")]
            lost = lost_times("gru_kf", v)
            rel = outs.figure(f"fig11_gru_vs_gru_kf_{_uuv(v).lower()}", lambda p, c=curves, lt=lost, v=v:
                              figures.error_panels(p, c, f"Fig. 11: {_uuv(v)} errors, GRU-only vs GRU-KF, "
                                                   f"loss rate {loss} ({len(lt)} lost, {where})", lt))
            doc.img(rel, f"Fig. 11 ({_uuv(v)}): errors with GRU-only vs GRU-KF; dotted red lines are the "
                         f"broadcasts {_uuv(v)} lost ({len(lost)}), {where}.")
    else:
        skipped.append("Fig. 11: needs estimators gru and gru_kf")

    lossy = [e for e in ESTIMATORS if e in present and e != "ideal"]
    if lossy and followers:
        counts = {v: len(lost_times(lossy[0], v)) for v in followers}
        v = max(followers, key=lambda f: (counts[f], -f))
        lost = lost_times(lossy[0], v)
        leader = by[(lossy[0], 0)]
        truth = leader[["x", "y", "psi"]].to_numpy(float)
        t = leader["t"].to_numpy()
        curves = []
        for e in lossy:
            hat = by[(e, v)][["hat_x", "hat_y", "hat_psi"]].to_numpy(float)
            d = hat - truth
            d[:, 2] = wrap_angle(d[:, 2])
            curves.append((e, d))
        window = None
        if len(lost):
            period = float((run.config.get("channel") or {}).get("broadcast_period_s", 4.0))
            last = lost[min(2, len(lost) - 1)]
            window = (max(t[0], lost[0] - 2 * period), min(t[-1], last + 3 * period))
        rel = outs.figure("leader_estimate", lambda p: figures.leader_estimate(
            p, t, curves, lost, window, f"Leader estimate used by {_uuv(v)} minus the true leader state ({where})"))
        doc.img(rel, f"Leader estimate error (x̂ − x, ŷ − y, ψ̂ − ψ) of {_uuv(v)} (the follower with the most lost "
                     f"packets, {len(lost)}) for {', '.join(lossy)}; dotted red lines are lost broadcasts"
                     + ("; right: zoom on the first losses" if window else "") + f"; {where}.")
    else:
        skipped.append("leader-estimate figure: no non-ideal estimator in this run")
    return skipped


def _comparison_rows(table: dict[str, dict[str, Stat]]) -> list[list[str]]:
    return [[est, *(stats[c.name].text() for c in COMPARISON)] for est, stats in table.items()]


def _realised_loss(run: Run) -> Stat:
    est = run.estimators[0]
    return Stat.of(episode_values(run.metrics, est, "realised_loss_rate", ("x",), over_followers="mean"))


def report_run(run: Run, out: Path) -> Path:
    outs = Outputs(out)
    s, cfg = run.summary, run.config
    card, card_where = find_model_card(run)
    doc = Doc([])
    title = f"uuvgrukf report: {run.path}"
    doc.h(1, title)
    m = cfg["metrics"]
    loss = _realised_loss(run)
    doc.ul([
        f"results of uuvgrukf {s.get('version')} (report by {__version__}), seed {s.get('seed')}, "
        f"**{s.get('episodes')} episodes** (Monte Carlo loss realisations), {s.get('steps')} steps of "
        f"dt = {s.get('dt')} s ({(cfg.get('scenario') or {}).get('duration_s')} s)",
        f"estimators: {', '.join(run.estimators)}",
        f"channel: {_channel_text(s.get('channel') or cfg.get('channel') or {})}; "
        f"**realised loss rate** {loss.text()} (mean over followers, 95 % interval over episodes)",
        f"KF transition: `{s.get('transition')}`; GRU features: `{s.get('features')}`",
        f"R_gru: {_rgru_text(card, s)}" + (f" — `{card_where}`" if card else f" — {card_where}")
        + ("" if set(GRU_ESTIMATORS) & set(run.estimators) else " (not used: no GRU estimator in this run)"),
        f"metrics (DESIGN §9): after t0 = {m.get('t0_s')} s; settling bands position {m.get('band_position')} m "
        f"(ideal) / {m.get('band_position_loss')} m (with loss), angle {m.get('band_angle')} rad, speed "
        f"{m.get('band_speed')} m/s, rate {m.get('band_rate')} rad/s",
    ])
    dev = _deviations(run)
    if dev:
        doc.p("**This run differs from the paper's set-up:** " + "; ".join(dev) + ". The verdicts below "
              "compare anyway; read them with that in mind.")

    doc.h(2, "Paper claims (MATH §10)")
    doc.p(f"Per episode the worst follower, then the mean and 95 % interval over episodes. Verdicts: a bound "
          f"(< or ≤) agrees when every episode meets it (the worst episode is shown); a value agrees when the "
          f"mean is within ±{100 * REL_TOL:.0f} % of the paper's; rows marked * are measurable proxies for "
          f"qualitative claims. Rows 7, 8 (set-up) and the rest of 14 and 18 are qualitative: see the figures.")
    results = claims(run)
    outs.table("claims", claims_frame(results))
    doc.table(
        ["#", "claim", "paper", "this run: mean [95 % CI]", "worst episode", "estimator · metric", "verdict",
         "note"],
        [[r.claim.row, r.claim.claim, PAPER_TEXT.get(r.claim.row, r.paper), r.value_text or
          (r.stat.text() if r.stat else "–"),
          _fmt(r.stat.worst) if r.stat and r.claim.relation != "paired" else "–", r.how, f"**{r.verdict}**",
          r.note] for r in results],
    )
    counts = {v: sum(r.verdict == v for r in results) for v in ("agree", "disagree", "not measured")}
    doc.p(", ".join(f"{n} {v}" for v, n in counts.items()) + ".")

    doc.h(2, "Estimator comparison")
    table = comparison(run)
    outs.table("comparison", comparison_frame(table))
    doc.table(["estimator", *(c.title for c in COMPARISON)], _comparison_rows(table))
    doc.p(f"Mean [95 % interval] over {s.get('episodes')} episodes of the worst follower (max over x, y, z; "
          f"RMSE and jitter RMS as the 3-D norm of the per-axis values). The position settling band is "
          f"{m.get('band_position')} m for ideal and {m.get('band_position_loss')} m for the others; "
          f"\"never\" counts episodes still outside the band at the end.")

    doc.h(2, "Figures")
    skipped = _figures(run, outs, doc)
    if skipped:
        doc.p("Skipped: " + "; ".join(skipped) + ".")
    doc.h(2, "Files")
    doc.ul([f"`{p}`" for p in sorted(outs.written)])
    return outs.finish(doc, title)


# ---------------------------------------------------------------------------------------------------------
# the sweep report


def _parse_override(text: str) -> tuple[str, str] | None:
    text = text.strip().lstrip("+~")
    if "=" not in text:
        return None
    key, value = text.split("=", 1)
    return (None if key.startswith("hydra") else (key, value))


def _overrides(job: Run | Failed) -> dict[str, str]:
    return dict(kv for kv in map(_parse_override, job.overrides) if kv)


def _number(value: object) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _flatten(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out |= _flatten(v, key + ".")
        else:
            out[key] = v
    return out


def swept_keys(jobs: Sequence[Run | Failed]) -> tuple[list[str], str, str]:
    """(every varying key, the one for the x axis, a note on how it was chosen)."""
    order = list(dict.fromkeys(k for j in jobs for k in _overrides(j)))
    varying = [k for k in order if len(_known_values(jobs, k)) > 1]
    source = "overrides"
    if not varying:  # e.g. separate runs passed together: compare their resolved configs
        flat = [_flatten(j.config) for j in jobs if isinstance(j, Run)]
        keys = list(dict.fromkeys(k for f in flat for k in f))
        varying = [k for k in keys if len({json.dumps(f.get(k)) for f in flat}) > 1 and k != "threads"]
        source = "config.yaml"
    if not varying:
        return [], DEFAULT_SWEEP_KEY, f"no parameter varies between the jobs; x axis {DEFAULT_SWEEP_KEY}"
    if len(varying) == 1:
        return varying, varying[0], f"swept parameter {varying[0]} (from the jobs' {source})"
    numeric = [k for k in varying if all(_number(_job_value(j, k)) is not None for j in jobs if isinstance(j, Run))]
    key = numeric[0] if numeric else varying[0]
    return varying, key, (f"several parameters vary ({', '.join(varying)}); x axis {key}, the first numeric "
                          f"one; the others give separate lines")


def _known_values(jobs: Sequence[Run | Failed], key: str) -> set[str]:
    """The distinct values of ``key``: a run's resolved config, a failed job's override (where it has one)."""
    values = (_job_value(j, key) for j in jobs if isinstance(j, Run) or key in _overrides(j))
    return {json.dumps(v, sort_keys=True, default=str) for v in values}


def _job_value(job: Run | Failed, key: str) -> object:
    if isinstance(job, Run):
        flat = _flatten(job.config)
        if key in flat:
            return flat[key]
    value = _overrides(job).get(key)
    if value is None:
        return None
    try:
        return yaml.safe_load(value)
    except yaml.YAMLError:
        return value


def _label(job: Run | Failed, root: Path | None) -> str:
    if root is not None:
        try:
            rel = job.path.resolve().relative_to(root)
            return str(rel) if str(rel) != "." else job.path.name
        except ValueError:
            pass
    return str(job.path)


def _common_root(jobs: Sequence[Run | Failed]) -> Path | None:
    import os

    try:
        return Path(os.path.commonpath([str(j.path.resolve()) for j in jobs]))
    except ValueError:
        return None


def report_sweep(jobs: list[Run | Failed], out: Path, dirs: Sequence[Path]) -> Path:
    outs = Outputs(out)
    runs = [j for j in jobs if isinstance(j, Run)]
    failed = [j for j in jobs if isinstance(j, Failed)]
    varying, key, how = swept_keys(jobs)
    root = _common_root(jobs)
    if root is not None and len(jobs) == 1:
        root = root.parent
    others = [k for k in varying if k != key]

    def describe(j: Run | Failed) -> str:
        o = _overrides(j)
        shown = [f"{k}={o[k]}" for k in varying if k in o] or [f"{k}={v}" for k, v in o.items()]
        return f"job {_label(j, root)} ({' '.join(shown)})" if shown else f"job {_label(j, root)}"

    doc = Doc([])
    title = f"uuvgrukf sweep report: {', '.join(str(d) for d in dirs)}"
    doc.h(1, title)
    first = runs[0]
    estimators = list(dict.fromkeys(e for r in runs for e in r.estimators))
    doc.ul([
        f"{len(jobs)} job(s): {len(runs)} with results, {len(failed)} failed; {how}",
        f"estimators: {', '.join(estimators)}; episodes per job: "
        f"{', '.join(sorted({str(r.summary.get('episodes')) for r in runs}))}",
        f"KF transition: {', '.join(sorted({str(r.summary.get('transition')) for r in runs}))}; GRU features: "
        f"{', '.join(sorted({str(r.summary.get('features')) for r in runs}))}; R_gru: "
        f"{_rgru_text(find_model_card(first)[0], first.summary)} (first job)",
        f"report by uuvgrukf {__version__}; results by "
        f"{', '.join(sorted({str(r.summary.get('version')) for r in runs}))}",
    ])
    if failed:
        doc.h(2, "Failed jobs")
        doc.ul([f"{describe(j)} failed: {j.error}" for j in failed])
        outs.table("failed_jobs", pd.DataFrame(
            [{"job": _label(j, root), "path": str(j.path), "overrides": " ".join(j.overrides), "error": j.error}
             for j in failed]))

    frames, claim_frames, rows, verdicts = [], [], [], []
    for j in runs:
        table = comparison(j)
        meta = {"job": _label(j, root), "path": str(j.path)} | {k: _job_value(j, k) for k in varying or [key]}
        f = comparison_frame(table)
        for i, (k, v) in enumerate(meta.items()):
            f.insert(i, k, [v] * len(f))
        frames.append(f)
        res = claims(j)
        cf = claims_frame(res)
        for i, (k, v) in enumerate(meta.items()):
            cf.insert(i, k, [v] * len(cf))
        claim_frames.append(cf)
        params = [str(_job_value(j, k)) for k in (varying or [key])]
        rows += [[_label(j, root), *params, est, *(stats[c.name].text() for c in COMPARISON)]
                 for est, stats in table.items()]
        verdicts.append([_label(j, root), *params,
                         *(str(sum(r.verdict == v for r in res)) for v in ("agree", "disagree", "not measured"))])
    combined = pd.concat(frames, ignore_index=True)
    outs.table("comparison_by_job", combined)
    outs.table("claims_by_job", pd.concat(claim_frames, ignore_index=True))

    doc.h(2, f"Metrics against {key}")
    _sweep_figures(combined, key, others, estimators, outs, doc)
    doc.h(2, "Estimator comparison per job")
    doc.table(["job", *(varying or [key]), "estimator", *(c.title for c in COMPARISON)], rows)
    doc.p("Mean [95 % interval] over episodes of the worst follower, as in a single-run report.")
    doc.h(2, "Paper claims per job")
    doc.table(["job", *(varying or [key]), "agree", "disagree", "not measured"], verdicts)
    doc.p("Row by row in `tables/claims_by_job.csv`; a single-run report on a job directory shows them in full.")
    doc.h(2, "Files")
    doc.ul([f"`{p}`" for p in sorted(outs.written)])
    return outs.finish(doc, title)


def _sweep_figures(combined: pd.DataFrame, key: str, others: list[str], estimators: list[str], outs: Outputs,
                   doc: Doc) -> None:
    xs = combined[key].tolist()
    numeric = all(_number(x) is not None for x in xs)
    ticks = None
    if numeric:
        xpos = np.array([_number(x) for x in xs], float)
    else:
        ticks = sorted({str(x) for x in xs})
        xpos = np.array([ticks.index(str(x)) for x in xs], float)
    frame = combined.assign(_x=xpos)
    if others:  # the other varying parameters: one line style per combination of their values
        frame = frame.assign(_variant=frame[others].astype(str).agg(", ".join, axis=1))
        variants = list(dict.fromkeys(frame["_variant"]))
    else:
        frame, variants = frame.assign(_variant=""), [""]
    titles = {c.name: c.title for c in COMPARISON}
    for name in SWEEP_FIGURES:
        lines = []
        for est in estimators:
            for i, variant in enumerate(variants):
                g = frame[(frame["estimator"] == est) & (frame["_variant"] == variant)].sort_values("_x")
                if g.empty:
                    continue
                label = est + (f" ({', '.join(others)} = {variant})" if others else "")
                lines.append((label, est, i, g["_x"].to_numpy(), g[f"{name}_mean"].to_numpy(float),
                              g[f"{name}_ci_low"].to_numpy(float), g[f"{name}_ci_high"].to_numpy(float)))
        rel = outs.figure(f"sweep_{name}", lambda p, n=name, ln=lines: figures.sweep_metric(
            p, ln, key, titles[n], f"{titles[n]} against {key}", ticks))
        doc.img(rel, f"{titles[name]} against {key}: mean over episodes of the worst follower, one line per "
                     f"estimator, band = 95 % interval.")


# ---------------------------------------------------------------------------------------------------------


def run_report(dirs: Sequence[Path], out: Path | None = None) -> Path:
    """Report on evaluate output; returns the path of ``report.md``.

    One run directory: the full single-run report. A sweep directory, or several directories (each a run or
    a sweep, reported together as one sweep): the sweep report. Default output ``<first dir>/report``.
    """
    dirs = [Path(d) for d in dirs]
    if not dirs:
        raise UserError("report: give at least one run or sweep directory")
    jobs = discover(dirs)
    out = Path(out) if out is not None else dirs[0] / "report"
    single = len(dirs) == 1 and (dirs[0] / "summary.json").is_file()
    path = report_run(jobs[0], out) if single else report_sweep(jobs, out, dirs)
    log.info("report: wrote %s", path)
    return path

"""Episode statistics (DESIGN §8-§9): the one reduction from metric rows to the numbers evaluate records.

Per episode: combine a metric's quantities per follower (``max``, or ``norm`` = the square root of the sum of
squares, e.g. the 3-D position RMSE from the per-axis ones), then reduce over the followers (``max`` = the worst
follower; ``min`` for the separation; ``mean`` for the loss rate). Over episodes: :func:`episode_stats`.
Besides: the paired difference of each estimator against ``kf`` per episode (:func:`paired`), the per-follower
statistics (:func:`by_follower`) and the leader-estimate RMSE by packet age pooled over episodes and followers
(:func:`estimate_by_age`).

The 95 % interval of a mean over episodes: for a signed quantity (the paired differences, :data:`SIGNED_METRICS`)
the Student-t interval mean +- t s / sqrt(n); for a non-negative metric (an error, a time, a rate) the
percentile bootstrap: the 2.5 % and 97.5 % quantiles of the means of :data:`BOOTSTRAP_RESAMPLES` resamples
(n values drawn with replacement). It stays inside the range of the values, so an RMSE never gets a negative
lower bound (a skewed sample's t-interval did: 1.87 [-0.30, 4.05] m under bursty loss) and a rate stays <= 1;
like any interval from few episodes it is too narrow for n of a handful. The resamples come from a fixed seed,
so the same values give the same interval (evaluate's summary and a report's recomputation agree).

The NaN rule, everywhere: a NaN (a settling time that never came) propagates through the per-episode reduction
(one follower that never settles makes the episode never settle); over episodes the mean and interval are those
of the finite values (``n`` of them), ``n_nan`` counts the others, and the worst episode is NaN when any is.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uuvgrukf.analysis.estimate import (
    AGE_BINS,
    AGE_METRICS,
    AGE_RMSE,
    AGE_STEPS,
    AOI_METRICS,
    ESTIMATE_METRICS,
    pooled_rmse,
)
from uuvgrukf.analysis.metrics import FOLLOWER_METRICS, METRICS, QUANTITIES, t975

POSITION = ("x", "y", "z")
LINK_FREE = ("ideal",)  # estimators that never use the acoustic link (DESIGN §5)
# of the link: not defined for the LINK_FREE estimators
LINK_METRICS = ("realised_loss_rate", *AGE_METRICS, *AOI_METRICS)
FOLLOWER_REDUCTION = {"min_separation_m": "min", "min_depth_m": "min", "realised_loss_rate": "mean",
                      "saturated_fraction": "max"}  # the rest: the worst (max)
REFERENCE = "kf"  # paired differences are taken against this estimator
SIGNED_METRICS = ("min_depth_m",)  # may be negative (above the surface): Student-t intervals


@dataclass(frozen=True)
class EpisodeStats:
    """One metric over episodes: mean and 95 % interval (module docstring) of the finite values, worst episode,
    counts."""

    mean: float
    ci95: tuple[float, float]
    worst: float  # the worst episode (max, or min where lower is worse); NaN if any episode is NaN
    n: int  # episodes with a finite value
    n_nan: int  # episodes without one (never settled)

    @property
    def n_total(self) -> int:
        return self.n + self.n_nan

    def to_dict(self) -> dict:
        return {"mean": self.mean, "ci95": list(self.ci95), "worst": self.worst, "n": self.n, "n_nan": self.n_nan}

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeStats:
        """From :meth:`to_dict` as summary.json stores it (strict JSON: a NaN was written as null)."""
        lo, hi = d["ci95"]
        return cls(_number(d["mean"]), (_number(lo), _number(hi)), _number(d.get("worst")), int(d["n"]),
                   int(d.get("n_nan", 0)))


STATS_KEYS = frozenset(("mean", "ci95", "worst", "n", "n_nan"))  # the keys of EpisodeStats.to_dict
AGE_CELL_KEYS = frozenset(("rmse_m", "steps", "episodes"))  # a cell of summary.json's "estimate_by_age"


def _number(v: object) -> float:
    return math.nan if v is None else float(v)


def nan_for_null(obj: object) -> object:
    """A summary read from strict JSON with its statistics as evaluate computed them: in every statistics
    dict (:meth:`EpisodeStats.to_dict`) and age cell (:func:`estimate_by_age`) a null number is NaN again.
    Other nulls keep their meaning (a column that does not apply, no model card) and stay None."""
    if isinstance(obj, list):
        return [nan_for_null(v) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if obj.keys() >= STATS_KEYS:
        return obj | {"mean": _number(obj["mean"]), "worst": _number(obj["worst"]),
                      "ci95": [_number(v) for v in obj["ci95"]]}
    if obj.keys() >= AGE_CELL_KEYS:
        return obj | {"rmse_m": _number(obj["rmse_m"])}
    return {k: nan_for_null(v) for k, v in obj.items()}


BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0  # fixed, not the run's seed: the interval is a function of the values alone
BOOTSTRAP_BLOCK = 2**20  # indices drawn at a time: at most about a million in memory


@functools.lru_cache(maxsize=16)
def _resample_indices(n: int) -> np.ndarray:
    """The bootstrap's ``(BOOTSTRAP_RESAMPLES, n)`` resample indices for a sample of ``n`` values (n small enough
    for one draw): they depend on n alone (fixed seed), so every statistic of the run shares one draw."""
    idx = np.random.default_rng(BOOTSTRAP_SEED).integers(0, n, (BOOTSTRAP_RESAMPLES, n))
    idx.flags.writeable = False
    return idx


def interval95(finite: np.ndarray, signed: bool = False) -> tuple[float, float]:
    """The 95 % interval of the mean of ``finite`` (n >= 2 values): Student-t for a signed quantity, else the
    percentile bootstrap (module docstring); a sample with a negative value is signed whatever the caller said."""
    n, mean = finite.size, float(finite.mean())
    if signed or finite.min() < 0:
        half = t975(n - 1) * float(finite.std(ddof=1)) / math.sqrt(n)
        return mean - half, mean + half
    block = max(1, BOOTSTRAP_BLOCK // n)  # resamples per draw
    if block >= BOOTSTRAP_RESAMPLES:  # one draw: the indices are cached per n
        means = finite[_resample_indices(n)].mean(1)
    else:
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        means = np.concatenate([finite[rng.integers(0, n, (min(block, BOOTSTRAP_RESAMPLES - i), n))].mean(1)
                                for i in range(0, BOOTSTRAP_RESAMPLES, block)])
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(lo), float(hi)


def episode_stats(values: np.ndarray | pd.Series, lower_is_worse: bool = False, signed: bool = False
                  ) -> EpisodeStats:
    """Statistics of one value per episode (the NaN rule and the interval in the module docstring; ``signed``
    for a quantity that may be negative, e.g. a paired difference)."""
    v = np.asarray(values, float)
    finite = v[np.isfinite(v)]
    n, n_nan = int(finite.size), int(v.size - finite.size)
    worst = math.nan if n_nan or n == 0 else float(finite.min() if lower_is_worse else finite.max())
    if n == 0:
        return EpisodeStats(math.nan, (math.nan, math.nan), worst, 0, n_nan)
    mean = float(finite.mean())
    if n == 1:
        return EpisodeStats(mean, (mean, mean), worst, 1, n_nan)
    return EpisodeStats(mean, interval95(finite, signed), worst, n, n_nan)


class Rows:
    """The rows of a ``metrics.parquet`` table (DESIGN §8) as arrays, keyed once for many reductions.

    Each (estimator, episode, vehicle) gets an integer key that sorts as a pivot on the three sorts them
    (estimator name, episode, vehicle), so that :meth:`per_episode` is a scatter into a (key, quantity) array and
    a reduction over each episode's contiguous followers instead of a pivot and a groupby per call.
    """

    def __init__(self, metrics: pd.DataFrame):
        self.metrics = metrics
        self.quantity = metrics["quantity"].astype(str).to_numpy()
        self.names, est = np.unique(metrics["estimator"].astype(str).to_numpy(), return_inverse=True)
        self.episodes, ep = np.unique(metrics["episode"].astype(int).to_numpy(), return_inverse=True)
        _, veh = np.unique(metrics["vehicle"].to_numpy(), return_inverse=True)
        self.n_veh = int(veh.max(initial=-1)) + 1
        self.key = (est.astype(np.int64) * self.episodes.size + ep) * self.n_veh + veh
        self._values: dict[str, np.ndarray] = {}

    def values(self, metric: str) -> np.ndarray:
        if metric not in self._values:
            self._values[metric] = self.metrics[metric].astype(float).to_numpy()
        return self._values[metric]

    def per_episode(self, metric: str, quantities: Sequence[str], over_quantities: str = "max",
                    over_followers: str = "max") -> Reduced:
        """One value per (estimator, episode), as :func:`per_episode` computes it."""
        want = np.isin(self.quantity, list(quantities))
        keys, pos = np.unique(self.key[want], return_inverse=True)  # the pivot's rows
        quantity, value = self.quantity[want], self.values(metric)[want]
        a = np.full((keys.size, len(quantities)), np.nan)
        for j, q in enumerate(quantities):
            mine = pos[quantity == q]
            if np.unique(mine).size < mine.size:
                raise ValueError("Index contains duplicate entries, cannot reshape")
            a[mine, j] = value[quantity == q]
        per_follower = a.max(1) if over_quantities == "max" else np.sqrt((a**2).sum(1))  # NaN propagates
        episode_key = keys // self.n_veh  # (estimator, episode) of each follower row
        starts = np.flatnonzero(np.r_[True, episode_key[1:] != episode_key[:-1]])[:keys.size]  # none if no rows
        if keys.size == 0:
            reduced = per_follower
        elif over_followers in ("max", "min"):  # numpy's reductions propagate NaN: a NaN follower, a NaN episode
            reduced = (np.maximum if over_followers == "max" else np.minimum).reduceat(per_follower, starts)
        else:  # pandas' reduction (its summation for the mean), NaN propagated the same way
            reduced = getattr(pd.Series(per_follower).groupby(episode_key, sort=True), over_followers)()
            nan = pd.Series(np.isnan(per_follower)).groupby(episode_key, sort=True).any()
            reduced = np.where(nan.to_numpy(bool), np.nan, reduced.to_numpy(float))
        episode_key = episode_key[starts]
        return Reduced(self.names[episode_key // self.episodes.size],
                       self.episodes[episode_key % self.episodes.size].astype(np.int64), reduced)


@dataclass(frozen=True)
class Reduced:
    """One value per (estimator, episode), sorted by estimator name then episode (:meth:`Rows.per_episode`)."""

    estimator: np.ndarray
    episode: np.ndarray
    value: np.ndarray

    def of(self, estimator: str) -> np.ndarray:
        """The values of one estimator in episode order (empty when it has no rows)."""
        return self.value[self.estimator == estimator]

    def series(self, estimator: str) -> pd.Series:
        """:meth:`of` as a Series indexed by episode (an empty float Series when the estimator has no rows)."""
        mine = self.estimator == estimator
        if not mine.any():
            return pd.Series(dtype=float)
        return pd.Series(self.value[mine], index=pd.Index(self.episode[mine], name="episode"), dtype=float)

    def to_series(self) -> pd.Series:
        index = pd.MultiIndex.from_arrays([pd.Index(self.estimator, dtype=str), self.episode],
                                          names=["estimator", "episode"])
        return pd.Series(self.value, index=index, dtype=float)


def per_episode(metrics: pd.DataFrame, metric: str, quantities: Sequence[str], over_quantities: str = "max",
                over_followers: str = "max") -> pd.Series:
    """One value per (estimator, episode): ``quantities`` combined per follower, then reduced over followers.

    ``metrics`` has the columns of ``metrics.parquet`` (DESIGN §8); NaN propagates (module docstring).
    """
    return Rows(metrics).per_episode(metric, quantities, over_quantities, over_followers).to_series()


def episode_values(metrics: pd.DataFrame, estimator: str, metric: str, quantities: Sequence[str],
                   over_quantities: str = "max", over_followers: str = "max") -> pd.Series:
    """:func:`per_episode` of one estimator, indexed by episode (empty when the estimator has no rows)."""
    return Rows(metrics).per_episode(metric, quantities, over_quantities, over_followers).series(estimator)


def applies(metric: str, estimator: str) -> bool:
    """False for a link metric of an estimator that never uses the link (ideal's loss rate is no result)."""
    return not (metric in LINK_METRICS and estimator in LINK_FREE)


@dataclass(frozen=True)
class Column:
    """One column of the estimator comparison: a metric reduced per episode, then over episodes."""

    name: str  # key in summary.json's "comparison" and CSV column prefix
    title: str  # what it measures, with its unit
    metric: str
    quantities: tuple[str, ...] = ("x",)  # a per-follower metric repeats over the quantities: any one serves
    over_quantities: str = "max"
    over_followers: str = "max"
    group: str = "formation"  # formation | estimate | phases: which report table shows it

    @property
    def lower_is_worse(self) -> bool:  # the follower reduction says which end is the worst
        return self.over_followers == "min"

    @property
    def signed(self) -> bool:
        return self.metric in SIGNED_METRICS


COMPARISON = (
    Column("max_position_error_m", "max abs position error after t0 [m]", "max_abs_after", POSITION),
    Column("position_rmse_m", "position RMSE (3-D) after t0 [m]", "rmse", POSITION, "norm"),
    Column("settle_time_position_s", "settling time, position [s]", "settle_time_s", POSITION),
    Column("position_jitter_max_m", "position jitter max [m/step]", "jitter_max", POSITION),
    Column("position_jitter_rms_m", "position jitter RMS (3-D) [m/step]", "jitter_rms", POSITION, "norm"),
    Column("min_separation_m", "min separation [m]", "min_separation_m", ("x",), "max", "min"),
    Column("min_depth_m", "shallowest depth, any follower [m] (< 0: broke the surface)", "min_depth_m", ("x",),
           "max", "min"),
    Column("realised_loss_rate", "realised loss rate", "realised_loss_rate", ("x",), "max", "mean"),
    Column("saturated_fraction", "time saturated (plant=hydro), worst follower", "saturated_fraction", ("x",)),
    *(Column(m, title, m, group="estimate") for m, title in (
        ("estimate_rmse_m", "leader-estimate RMSE after t0 [m]"),
        ("estimate_max_m", "leader-estimate max error after t0 [m]"),
        ("estimate_before_packet_mean_m", "leader-estimate error before a packet, mean [m]"),
        ("estimate_before_packet_max_m", "leader-estimate error before a packet, max [m]"),
        ("aoi_mean_s", "age of information, time average [s]"),
        ("aoi_peak_s", "age of information, mean peak [s]"))),
    *(Column(f"{what}_{stat}_{phase}_m", f"{label} {stat_label}, {phase_label} [m]", f"{what}_{stat}_{phase}_m",
             group="phases")
      for what, label in (("position", "position"), ("estimate", "leader-estimate"))
      for stat, stat_label in (("rmse", "RMSE"), ("max", "max error"))
      for phase, phase_label in (("steady", "steady"), ("manoeuvre", "manoeuvring"))),
)
COLUMNS = {c.name: c for c in COMPARISON}
PAIRED = ("max_position_error_m", "position_rmse_m", "estimate_rmse_m", "estimate_max_m",
          "estimate_before_packet_mean_m", "estimate_before_packet_max_m")  # paired against REFERENCE


def comparison(metrics: pd.DataFrame, estimators: Sequence[str]) -> dict[str, dict[str, EpisodeStats | None]]:
    """The estimator comparison: per estimator and :data:`COMPARISON` column, the episode statistics (None
    where the column does not apply, see :func:`applies`)."""
    rows = Rows(metrics)
    per = {c.name: rows.per_episode(c.metric, c.quantities, c.over_quantities, c.over_followers)
           for c in COMPARISON}

    def stats(c: Column, est: str) -> EpisodeStats | None:
        return episode_stats(per[c.name].of(est), c.lower_is_worse, c.signed) if applies(c.metric, est) else None

    return {est: {c.name: stats(c, est) for c in COMPARISON} for est in estimators}


def summarise(metrics: pd.DataFrame, estimators: Sequence[str]) -> dict:
    """summary.json's ``"summary"``: per estimator, metric and quantity the episode statistics of the worst
    follower; the follower metrics (separation, loss rate) once per estimator, None where they do not apply."""
    out: dict = {}
    rows = Rows(metrics)
    per = {(m, q): rows.per_episode(m, (q,)) for m in METRICS for q in QUANTITIES}
    per |= {(m, "x"): rows.per_episode(m, ("x",), over_followers=FOLLOWER_REDUCTION[m]) for m in FOLLOWER_METRICS}
    per |= {(m, "x"): rows.per_episode(m, ("x",)) for m in ESTIMATE_METRICS}

    def stats(metric: str, q: str, est: str) -> dict | None:
        if not applies(metric, est):
            return None
        return episode_stats(per[(metric, q)].of(est), FOLLOWER_REDUCTION.get(metric) == "min",
                             metric in SIGNED_METRICS).to_dict()

    for est in estimators:
        out[est] = {m: {q: stats(m, q, est) for q in QUANTITIES} for m in METRICS}
        out[est] |= {m: stats(m, "x", est) for m in (*FOLLOWER_METRICS, *ESTIMATE_METRICS)}
    return out


def by_follower(metrics: pd.DataFrame, estimators: Sequence[str]) -> dict:
    """summary.json's ``"followers"``: per estimator, follower (``"UUV2"``, ...) and per-follower metric
    (separation, loss rate, :data:`estimate.ESTIMATE_METRICS`), the statistics over episodes."""
    rows = metrics.loc[metrics["quantity"].astype(str) == "x"]
    names = [m for m in (*FOLLOWER_METRICS, *ESTIMATE_METRICS) if m in rows.columns]
    estimator = rows["estimator"].astype(str).to_numpy()
    vehicle, episode = rows["vehicle"].to_numpy(), rows["episode"].to_numpy()
    values = {m: rows[m].to_numpy() for m in names}
    out: dict = {}
    for est in estimators:
        mine = np.flatnonzero(estimator == est)
        mine = mine[np.lexsort((episode[mine], vehicle[mine]))]  # by vehicle, then episode
        out[est] = {}
        for v in np.unique(vehicle[mine]):
            f = mine[vehicle[mine] == v]
            out[est][f"UUV{int(v) + 1}"] = {m: _follower_stats(values[m][f], m, est) for m in names}
    return out


def _follower_stats(values: np.ndarray, metric: str, est: str) -> dict | None:
    return episode_stats(values, signed=metric in SIGNED_METRICS).to_dict() if applies(metric, est) else None


def paired(metrics: pd.DataFrame, estimators: Sequence[str], reference: str = REFERENCE
           ) -> dict[str, dict[str, EpisodeStats]]:
    """Per estimator (the reference left out) and :data:`PAIRED` column, the statistics over episodes of the
    paired difference estimator - reference (same episode, same loss masks); empty without the reference. An
    episode where either side is NaN is NaN (``n_nan``). A difference is signed: Student-t intervals."""
    if reference not in estimators:
        return {}
    out: dict[str, dict[str, EpisodeStats]] = {}
    rows = Rows(metrics)
    for name in PAIRED:
        c = COLUMNS[name]
        per = rows.per_episode(c.metric, c.quantities, c.over_quantities, c.over_followers)
        ref = per.series(reference)
        for est in estimators:
            if est != reference:
                mine = per.series(est)
                out.setdefault(est, {})[name] = episode_stats(mine - ref.reindex(mine.index), signed=True)
    return out


def paired_summary(metrics: pd.DataFrame, estimators: Sequence[str], reference: str = REFERENCE) -> dict:
    """summary.json's ``"paired"``: the reference and :func:`paired` as plain dicts."""
    return {"reference": reference if reference in estimators else None,
            "differences": {est: {k: s.to_dict() for k, s in cols.items()}
                            for est, cols in paired(metrics, estimators, reference).items()}}


def estimate_by_age(metrics: pd.DataFrame, estimators: Sequence[str]) -> dict:
    """summary.json's ``"estimate_by_age"``: per estimator, the leader-estimate RMSE in each packet-age bin
    (:data:`estimate.AGE_BINS`) pooled over every step after t0 of every episode and follower, with the step
    count and the number of episodes contributing; None for the estimators that never use the link."""
    rows = metrics.loc[metrics["quantity"].astype(str) == "x"]
    out: dict = {"bins_s": [[lo, hi if math.isfinite(hi) else None] for _, lo, hi in AGE_BINS], "estimators": {}}
    for est in estimators:
        mine = rows.loc[rows["estimator"].astype(str) == est]
        if not applies(AGE_RMSE[0], est):
            out["estimators"][est] = None
            continue
        cells = {}
        for (name, _, _), r, n in zip(AGE_BINS, AGE_RMSE, AGE_STEPS, strict=True):
            rmse, steps = pooled_rmse(mine[r], mine[n])
            cells[name] = {"rmse_m": rmse, "steps": steps,
                           "episodes": int(mine.loc[mine[n] > 0, "episode"].nunique())}
        out["estimators"][est] = cells
    return out


def comparison_summary(metrics: pd.DataFrame, estimators: Sequence[str]) -> dict:
    """summary.json's ``"comparison"``: :func:`comparison` as plain dicts (None where a column does not apply)."""
    return {est: {name: None if s is None else s.to_dict() for name, s in cols.items()}
            for est, cols in comparison(metrics, estimators).items()}

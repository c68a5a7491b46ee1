"""analysis.stats: summary.json's intervals against a hand computation on a real run, the NaN rule, and the
interval of a non-negative metric (bootstrap) against a signed one (Student-t)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import background
from scipy.stats import t as student_t

from uuvgrukf.analysis import stats
from uuvgrukf.analysis.estimate import AGE_METRICS, ESTIMATE_METRICS
from uuvgrukf.analysis.metrics import METRICS, QUANTITIES

EPISODES = 4
ESTIMATORS = ("ideal", "hold", "kf")


RUN = background(__file__, ("evaluate", "debug=tiny", f"evaluate.episodes={EPISODES}",
                            f"evaluate.estimators=[{','.join(ESTIMATORS)}]", "hydra.run.dir=run"))


@pytest.fixture(scope="module")
def run() -> Path:
    """A real ``evaluate debug=tiny`` run through the CLI's code path (no GRU estimator: no training needed), made
    beside the tests (conftest.Background)."""
    return RUN.result()[0] / "run"


def bootstrap_by_hand(finite: np.ndarray, resamples: int = 2000, seed: int = 0) -> list[float]:
    """Percentile bootstrap of the mean, one resample at a time: n values drawn with replacement, its mean;
    the 2.5 % and 97.5 % quantiles of those means."""
    rng = np.random.default_rng(seed)
    means = [finite[rng.integers(0, finite.size, finite.size)].mean() for _ in range(resamples)]
    return [float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))]


def by_hand(values: np.ndarray, lower_is_worse: bool = False) -> dict:
    """Mean, bootstrap 95 % interval of the finite values (every metric here is non-negative), worst episode
    (NaN if any is NaN), counts."""
    finite = values[np.isfinite(values)]
    n = finite.size
    mean = finite.mean() if n else math.nan
    ci = bootstrap_by_hand(finite) if n > 1 else [mean, mean]
    worst = math.nan if n < values.size else (finite.min() if lower_is_worse else finite.max())
    return {"mean": mean, "ci95": ci, "worst": worst, "n": n, "n_nan": values.size - n}


def assert_entry(got: dict, want: dict) -> None:
    assert got["n"] == want["n"] and got["n_nan"] == want["n_nan"], (got, want)
    for k in ("mean", "worst"):
        assert got[k] == pytest.approx(want[k], rel=1e-12, nan_ok=True), (k, got, want)
    assert got["ci95"] == pytest.approx(want["ci95"], rel=1e-12, nan_ok=True), (got, want)


def worst_follower(metrics: pd.DataFrame, est: str, metric: str, quantities, per_follower=np.max,
                   over_followers=np.max) -> np.ndarray:
    """Per episode: ``per_follower`` over the quantities of each follower, then ``over_followers``; a NaN
    anywhere makes the episode NaN (numpy's reductions propagate it)."""
    sub = metrics[(metrics["estimator"] == est) & metrics["quantity"].isin(quantities)]
    out = []
    for _, episode in sub.groupby("episode"):
        per = [per_follower(f[metric].to_numpy(float)) for _, f in episode.groupby("vehicle")]
        out.append(over_followers(np.array(per)))
    return np.array(out)


def test_the_t_quantile_is_the_textbook_one():
    assert student_t.ppf(0.975, EPISODES - 1) == pytest.approx(3.182, abs=5e-4)  # t table, 3 d.o.f., two-sided 95 %


def test_summary_json_intervals_match_a_hand_computation(run):
    summary = stats.nan_for_null(json.loads((run / "summary.json").read_text()))
    metrics = pd.read_parquet(run / "metrics.parquet")
    metrics["estimator"] = metrics["estimator"].astype(str)
    metrics["quantity"] = metrics["quantity"].astype(str)
    assert summary["episodes"] == EPISODES and set(summary["summary"]) == set(ESTIMATORS)
    for est in ESTIMATORS:
        for metric in METRICS:
            for q in QUANTITIES:
                assert_entry(summary["summary"][est][metric][q], by_hand(worst_follower(metrics, est, metric, [q])))
        assert_entry(summary["summary"][est]["min_separation_m"],
                     by_hand(worst_follower(metrics, est, "min_separation_m", ["x"], over_followers=np.min), True))
        cmp = summary["comparison"][est]
        xyz = ["x", "y", "z"]
        assert_entry(cmp["max_position_error_m"], by_hand(worst_follower(metrics, est, "max_abs_after", xyz)))
        norm = lambda v: np.sqrt((v**2).sum())  # noqa: E731  (3-D RMSE from the per-axis ones)
        assert_entry(cmp["position_rmse_m"], by_hand(worst_follower(metrics, est, "rmse", xyz, norm)))
        assert_entry(cmp["settle_time_position_s"], by_hand(worst_follower(metrics, est, "settle_time_s", xyz)))
        assert_entry(cmp["min_separation_m"],
                     by_hand(worst_follower(metrics, est, "min_separation_m", ["x"], over_followers=np.min), True))
        loss = by_hand(worst_follower(metrics, est, "realised_loss_rate", ["x"], over_followers=np.mean))
        if est == "ideal":  # never uses the link: no loss rate
            assert summary["summary"][est]["realised_loss_rate"] is None and cmp["realised_loss_rate"] is None
        else:
            assert_entry(summary["summary"][est]["realised_loss_rate"], loss)
            assert_entry(cmp["realised_loss_rate"], loss)
    assert set(summary["comparison"]["kf"]) == {c.name for c in stats.COMPARISON}


def test_a_never_settled_episode_counts_in_n_nan_and_makes_the_worst_nan(run):
    """On the real run: hold never gets its position back inside the 0.4 m band (no packet is exact enough)."""
    summary = stats.nan_for_null(json.loads((run / "summary.json").read_text()))
    metrics = pd.read_parquet(run / "metrics.parquet")
    settle = worst_follower(metrics, "hold", "settle_time_s", ["x", "y", "z"])
    assert np.isnan(settle).any()
    entry = summary["comparison"]["hold"]["settle_time_position_s"]
    assert entry["n_nan"] == int(np.isnan(settle).sum()) and entry["n"] == EPISODES - entry["n_nan"]
    assert math.isnan(entry["worst"])


def test_the_nan_rule_on_a_mixed_case():
    """One follower never settles in episode 1: that episode is NaN; mean and interval of the other two."""
    rows = []
    values = {(0, 1): 10.0, (0, 2): 12.0, (1, 1): 11.0, (1, 2): math.nan, (2, 1): 20.0, (2, 2): 8.0}
    for (episode, vehicle), v in values.items():
        for q in QUANTITIES:
            rows.append({"episode": episode, "estimator": "kf", "vehicle": vehicle, "quantity": q,
                         **{m: v for m in METRICS}, "min_separation_m": v, "min_depth_m": v, "realised_loss_rate": 0.1,
                         "saturated_fraction": 0.0, **{m: v for m in (*ESTIMATE_METRICS, *AGE_METRICS)}})
    metrics = pd.DataFrame(rows)
    per = stats.episode_values(metrics, "kf", "settle_time_s", ("x", "y"))
    np.testing.assert_array_equal(per.to_numpy(), [12.0, np.nan, 20.0])
    s = stats.episode_stats(per)
    assert (s.mean, s.n, s.n_nan, s.n_total) == (16.0, 2, 1, 3) and math.isnan(s.worst)
    assert list(s.ci95) == pytest.approx(bootstrap_by_hand(np.array([12.0, 20.0])))
    # the per-quantity summary and the comparison apply the same rule
    entry = stats.summarise(metrics, ["kf"])["kf"]["settle_time_s"]["x"]
    assert (entry["mean"], entry["n"], entry["n_nan"]) == (16.0, 2, 1) and math.isnan(entry["worst"])
    cmp = stats.comparison(metrics, ["kf"])["kf"]
    assert (cmp["settle_time_position_s"].n_nan, cmp["settle_time_position_s"].mean) == (1, 16.0)
    # the separation: the closest follower per episode, the closest episode is the worst (NaN where unknown)
    assert cmp["min_separation_m"].n_nan == 1 and math.isnan(cmp["min_separation_m"].worst)
    assert stats.episode_stats([10.0, 8.0, 11.0], lower_is_worse=True).worst == 8.0
    # the depth is signed (< 0: above the surface): Student-t, though every depth here is positive
    half = student_t.ppf(0.975, 1) * np.std([10.0, 8.0], ddof=1) / math.sqrt(2)
    assert cmp["min_depth_m"].ci95 == pytest.approx((9.0 - half, 9.0 + half), rel=1e-12)


def test_episode_stats_edge_cases():
    one = stats.episode_stats([3.0])
    assert (one.mean, one.ci95, one.worst, one.n, one.n_nan) == (3.0, (3.0, 3.0), 3.0, 1, 0)
    none = stats.episode_stats([math.nan, math.nan])
    assert (none.n, none.n_nan) == (0, 2) and all(math.isnan(v) for v in (none.mean, *none.ci95, none.worst))
    empty = stats.episode_stats([])
    assert empty.n_total == 0 and math.isnan(empty.mean)
    assert stats.EpisodeStats.from_dict(stats.episode_stats([1.0, 2.0, 4.0]).to_dict()) == \
        stats.episode_stats([1.0, 2.0, 4.0])
    assert stats.episode_values(pd.DataFrame(
        {"episode": [0], "estimator": ["kf"], "vehicle": [1], "quantity": ["x"], "rmse": [1.0]}),
        "hold", "rmse", ("x",)).empty


def test_a_non_negative_metric_never_gets_a_negative_lower_bound():
    """An RMSE-like sample, skewed by one bad episode: its Student-t interval reaches below 0; the bootstrap's
    stays in [0, inf), holds the mean, and is the same on every call. A signed quantity keeps Student-t."""
    rmse = np.array([0.01, 0.02, 0.015, 5.0, 0.03, 0.012])
    n, mean = rmse.size, rmse.mean()
    half = student_t.ppf(0.975, n - 1) * rmse.std(ddof=1) / math.sqrt(n)
    assert mean - half < 0  # the interval the summary used to give
    s = stats.episode_stats(rmse)
    lo, hi = s.ci95
    assert 0 <= lo <= s.mean <= hi and s.mean == pytest.approx(mean)
    assert hi <= rmse.max()  # a bounded metric (a rate) stays within its bounds
    assert stats.episode_stats(rmse) == s
    assert [lo, hi] == pytest.approx(bootstrap_by_hand(rmse), rel=1e-12)
    signed = stats.episode_stats(rmse, signed=True)
    assert signed.ci95 == pytest.approx((mean - half, mean + half), rel=1e-12)
    negative = stats.episode_stats(rmse - 1.0)  # a value below 0: the quantity is signed after all
    assert negative.ci95 == pytest.approx((mean - 1.0 - half, mean - 1.0 + half), rel=1e-12)
    assert stats.episode_stats([0.0, 0.0, 0.0]).ci95 == (0.0, 0.0)


def test_paired_differences_keep_the_student_t_interval():
    """kf - hold per episode is signed: mean +- t s / sqrt(n), even where every difference is positive."""
    rows = [{"episode": e, "estimator": est, "vehicle": 1, "quantity": q, "max_abs_after": v}
            for e in range(4) for est, v in (("kf", 1.0 + 0.1 * e), ("hold", 2.0 + 0.5 * e * e)) for q in "xyz"]
    metrics = pd.DataFrame(rows)
    for m in stats.PAIRED:  # only max_position_error_m is filled in here
        metrics[stats.COLUMNS[m].metric] = metrics.get(stats.COLUMNS[m].metric, 0.0)
    d = stats.paired(metrics, ["kf", "hold"])["hold"]["max_position_error_m"]
    diff = np.array([(2.0 + 0.5 * e * e) - (1.0 + 0.1 * e) for e in range(4)])
    half = student_t.ppf(0.975, 3) * diff.std(ddof=1) / 2.0
    assert d.ci95 == pytest.approx((diff.mean() - half, diff.mean() + half), rel=1e-12)


def test_null_statistics_read_back_as_nan_and_other_nulls_stay_none():
    """summary.json is strict JSON: NaN is written as null; the readers take a statistic's null as NaN."""
    from uuvgrukf.io import json_text

    summary = {"model_card": None, "comparison": {"kf": {"settle": stats.episode_stats([math.nan]).to_dict(),
                                                         "loss": None}},
               "estimate_by_age": {"bins_s": [[20.0, None]],
                                   "estimators": {"kf": {"0_4": {"rmse_m": math.nan, "steps": 0, "episodes": 0}}}}}
    text = json_text(summary)
    assert "NaN" not in text
    back = stats.nan_for_null(json.loads(text))
    assert back["model_card"] is None and back["comparison"]["kf"]["loss"] is None
    assert back["estimate_by_age"]["bins_s"] == [[20.0, None]]
    settle = back["comparison"]["kf"]["settle"]
    assert all(math.isnan(v) for v in (settle["mean"], settle["worst"], *settle["ci95"]))
    assert math.isnan(back["estimate_by_age"]["estimators"]["kf"]["0_4"]["rmse_m"])
    assert stats.EpisodeStats.from_dict(json.loads(text)["comparison"]["kf"]["settle"]).n_nan == 1

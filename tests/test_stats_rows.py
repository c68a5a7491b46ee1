"""analysis.stats.Rows, the arrays behind every per-episode reduction, against the pivot and groupby it replaced:
rows in any order, a missing cell, NaN, every reduction over quantities and over followers, and the refusal of a
duplicated row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uuvgrukf.analysis import stats
from uuvgrukf.analysis.metrics import QUANTITIES


def pivot_per_episode(metrics: pd.DataFrame, metric: str, quantities, over_quantities: str, over_followers: str
                      ) -> pd.Series:
    """The reduction as a pivot and a groupby (how summary.json was computed before Rows): quantities combined
    per follower, then reduced over followers; a NaN anywhere makes the episode NaN."""
    sub = metrics.loc[metrics["quantity"].astype(str).isin(quantities)]
    frame = pd.DataFrame({"estimator": sub["estimator"].astype(str), "episode": sub["episode"].astype(int),
                          "vehicle": sub["vehicle"], "quantity": sub["quantity"].astype(str),
                          "value": sub[metric].astype(float)})
    wide = frame.pivot(index=["estimator", "episode", "vehicle"], columns="quantity", values="value")
    a = wide.reindex(columns=list(quantities)).to_numpy(float)
    per_follower = a.max(1) if over_quantities == "max" else np.sqrt((a**2).sum(1))
    s = pd.Series(per_follower, index=wide.index.droplevel("vehicle"), dtype=float)
    reduced = getattr(s.groupby(level=["estimator", "episode"]), over_followers)()
    return reduced.mask(s.isna().groupby(level=["estimator", "episode"]).any())


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    """Three estimators (not in name order), episodes 3-7, followers 1-3, in shuffled row order, with NaNs and
    one missing cell (a follower without its z row)."""
    rng = np.random.default_rng(7)
    rows = [{"episode": e, "estimator": est, "vehicle": v, "quantity": q}
            for est in ("kf", "hold", "gru_kf") for e in range(3, 8) for v in (1, 2, 3) for q in QUANTITIES]
    metrics = pd.DataFrame(rows)
    metrics["rmse"] = rng.uniform(0.1, 3.0, len(metrics))
    metrics.loc[rng.random(len(metrics)) < 0.03, "rmse"] = np.nan
    metrics = metrics.drop(index=metrics.index[(metrics.estimator == "hold") & (metrics.episode == 5)
                                               & (metrics.vehicle == 2) & (metrics.quantity == "z")])
    metrics = metrics.sample(frac=1.0, random_state=3).reset_index(drop=True)
    for c in ("estimator", "quantity"):
        metrics[c] = metrics[c].astype("category")
    return metrics


@pytest.mark.parametrize("quantities", [("x",), ("x", "y", "z"), ("psi_dot", "x")])
@pytest.mark.parametrize("over_quantities", ["max", "norm"])
@pytest.mark.parametrize("over_followers", ["max", "min", "mean"])
def test_rows_reduce_as_the_pivot_did(table, quantities, over_quantities, over_followers):
    want = pivot_per_episode(table, "rmse", quantities, over_quantities, over_followers)
    got = stats.per_episode(table, "rmse", quantities, over_quantities, over_followers)
    assert got.index.equals(want.index) and list(got.index.names) == ["estimator", "episode"]
    np.testing.assert_array_equal(got.to_numpy(), want.to_numpy())
    assert np.isnan(got.to_numpy()).any()  # the NaN rule is exercised
    for est in ("kf", "hold", "gru_kf"):
        pd.testing.assert_series_equal(stats.episode_values(table, est, "rmse", quantities, over_quantities,
                                                            over_followers), want.xs(est, level="estimator"))


def test_a_duplicated_row_is_refused(table):
    with pytest.raises(ValueError, match="duplicate"):
        stats.per_episode(pd.concat([table, table[table.quantity == "y"].iloc[:1]], ignore_index=True), "rmse",
                          ("x", "y"))

"""analysis.estimate: the leader-estimate, phase and packet-age metrics against hand computations on a small
synthetic record, through evaluate's metrics_table; the summary's reductions of them on a real run."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import background

from uuvgrukf.analysis import estimate as E_
from uuvgrukf.analysis import stats
from uuvgrukf.config import Config
from uuvgrukf.schema import METRIC_COLUMNS
from uuvgrukf.sim.rollout import Record
from uuvgrukf.stages.evaluate import metrics_table

T, DT, PERIOD, T0 = 17, 1.0, 4.0, 2.0  # broadcasts at t = 0, 4, 8, 12, 16; metrics from t = 2 s
EPISODES, F = 2, 2


def synthetic() -> tuple[Config, Record, dict]:
    """Two episodes of one estimator, two followers, 17 steps of 1 s; random errors, hand-picked packets and
    commands (episode 0: a yaw-rate change at t = 9 s; episode 1: also a dive-rate change at t = 14 s)."""
    rng = np.random.default_rng(3)
    B, N = EPISODES, F + 1
    t = np.arange(T) * DT
    eta = rng.normal(size=(B, T, N, 5))
    e_pos = rng.normal(size=(B, T, N, 5))
    eta_d = eta - e_pos
    est_err = rng.normal(size=(B, T, F, 3))
    hat = np.concatenate([eta[:, :, :1, :3] + est_err, rng.normal(size=(B, T, F, 7))], -1)
    broadcast = np.arange(T) % 4 == 0
    received = np.zeros((B, T, F), bool)
    for b, f, k in [(0, 0, 4), (0, 0, 12), (0, 0, 16), (0, 1, 0), (1, 0, 4), (1, 0, 8), (1, 0, 12),
                    (1, 0, 16), (1, 1, 16)]:
        received[b, k, f] = True
    yaw = np.zeros((B, T))
    yaw[:, 9:] = 0.05
    dive = np.zeros((B, T))
    dive[1, 14:] = 0.1
    given = {"t": t, "eta": eta, "eta_dot": rng.normal(size=eta.shape), "eta_d": eta_d,
             "eta_dot_d": rng.normal(size=eta.shape), "hat": hat, "u_lin": np.zeros_like(eta), "broadcast": broadcast,
             "received": received, "yaw_cmd": yaw, "dive_cmd": dive}
    plant = {"tau": np.full(eta.shape, np.nan), "saturated": np.zeros(eta.shape[:3], bool)}  # what plant=fl records
    rec = Record(**given, **{f.name: plant[f.name] for f in fields(Record) if f.name in plant})
    cfg = Config()
    cfg = replace(cfg, scenario=replace(cfg.scenario, dt=DT, duration_s=T * DT),
                  channel=replace(cfg.channel, broadcast_period_s=PERIOD), metrics=replace(cfg.metrics, t0_s=T0))
    truth = {"e": e_pos[:, :, 1:, :3], "d": np.linalg.norm(est_err, axis=-1), "received": received,
             "changes": {0: [9], 1: [9, 14]}}
    return cfg, rec, truth


def manoeuvring_steps(truth: dict, b: int, f: int) -> set[int]:
    """Steps k with a command change j <= k that is recent (t_k - t_j < T_b) or newer than the follower's last
    received packet before or at k (t = 0 counts)."""
    rec = truth["received"][b, :, f]
    last = [max([m for m in range(k + 1) if rec[m]], default=0) for k in range(T)]
    return {k for k in range(T) for j in truth["changes"][b] if j <= k and ((k - j) * DT < PERIOD or j > last[k])}


def by_hand(truth: dict, b: int, f: int) -> dict[str, float]:
    """Every per-follower metric of follower f in episode b, by loops over the steps (the module docstring)."""
    d, e, rec = truth["d"][b, :, f], truth["e"][b, :, f], truth["received"][b, :, f]
    after = [k for k in range(T) if k * DT >= T0]
    man = manoeuvring_steps(truth, b, f)
    before = [d[k - 1] for k in range(1, T) if rec[k] and (k - 1) * DT >= T0]

    def rms(v):
        return math.sqrt(sum(x * x for x in v) / len(v)) if v else math.nan

    def mx(v):
        return max(v) if v else math.nan

    out = {"estimate_rmse_m": rms([d[k] for k in after]), "estimate_max_m": mx([d[k] for k in after]),
           "estimate_before_packet_mean_m": sum(before) / len(before) if before else math.nan,
           "estimate_before_packet_max_m": mx(before)}
    for phase, steps in (("steady", [k for k in after if k not in man]), ("manoeuvre", [k for k in after if k in man])):
        out[f"position_rmse_{phase}_m"] = rms([math.sqrt(sum(e[k] ** 2)) for k in steps])
        out[f"position_max_{phase}_m"] = mx([abs(x) for k in steps for x in e[k]])
        out[f"estimate_rmse_{phase}_m"] = rms([d[k] for k in steps])
        out[f"estimate_max_{phase}_m"] = mx([d[k] for k in steps])
    last, ages = 0, []
    for k in range(T):
        last = k if rec[k] else last
        ages.append((k - last) * DT)
    for name, lo, hi in E_.AGE_BINS:
        steps = [k for k in after if lo <= ages[k] < hi]
        out[f"estimate_rmse_age_{name}_m"] = rms([d[k] for k in steps])
        out[f"estimate_steps_age_{name}"] = len(steps)
    return out


def test_metrics_table_matches_the_hand_computation():
    cfg, rec, truth = synthetic()
    table = metrics_table(cfg, rec, ["kf"], EPISODES)
    assert list(table.columns) == list(METRIC_COLUMNS)
    assert set(E_.ESTIMATE_METRICS) | set(E_.AGE_METRICS) <= set(table.columns)
    for b in range(EPISODES):
        for f in range(F):
            rows = table[(table["episode"] == b) & (table["vehicle"] == f + 1)]
            assert len(rows) == 10  # one per quantity; a per-follower metric repeats over them
            want = by_hand(truth, b, f)
            for name, value in want.items():
                got = rows[name].to_numpy(float)
                assert np.all(got == got[0]) or np.isnan(got).all(), name
                assert got[0] == pytest.approx(value, rel=1e-12, nan_ok=True), (b, f, name)
    # the hand-picked case covers a follower with no packet after t = 0 (episode 0, UUV3): no error before a
    # packet (NaN) and ages up to 16 s; ages in the > 20 s bin never arise in 17 s (NaN, 0 steps)
    lonely = table[(table["episode"] == 0) & (table["vehicle"] == 2)].iloc[0]
    assert math.isnan(lonely["estimate_before_packet_mean_m"]) and lonely["estimate_steps_age_12_20"] == 5
    assert table["estimate_steps_age_20_up"].eq(0).all() and table["estimate_rmse_age_20_up_m"].isna().all()


def test_the_split_is_consistent_with_the_whole():
    """Steady and manoeuvring steps partition the steps after t0: RMSEs recombine, maxima are the larger one."""
    cfg, rec, truth = synthetic()
    table = metrics_table(cfg, rec, ["kf"], EPISODES)
    rows = table[table["quantity"] == "x"]
    lossless = {0: 4, 1: 7}  # t = 9-12 s; and 14-16 s (the run ends at 16 s): the plan-only rule's count
    extended = 0
    for _, r in rows.iterrows():
        b, f = int(r["episode"]), int(r["vehicle"]) - 1
        after = {k for k in range(T) if k * DT >= T0}
        man = len(manoeuvring_steps(truth, b, f) & after)
        assert man >= lossless[b]  # loss only adds manoeuvring steps
        extended += man > lossless[b]
        steady = (T - 2) - man
        whole = math.sqrt((steady * r["estimate_rmse_steady_m"] ** 2 + man * r["estimate_rmse_manoeuvre_m"] ** 2)
                          / (T - 2))
        assert whole == pytest.approx(r["estimate_rmse_m"], rel=1e-12)
        assert max(r["estimate_max_steady_m"], r["estimate_max_manoeuvre_m"]) == r["estimate_max_m"]
        steps = [r[f"estimate_steps_age_{n}"] for n, _, _ in E_.AGE_BINS]
        assert sum(steps) == T - 2  # every step after t0 has one age bin
    assert extended > 0  # some follower missed the packet after a change: its phase lasted longer


def test_the_building_blocks_on_known_cases():
    change = E_.changes(np.array([0.0, 0, 1, 1, 1, 1, 1, 2]), np.zeros(8))
    np.testing.assert_array_equal(change, [0, 0, 1, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(E_.manoeuvring(change, 3), [0, 0, 1, 1, 1, 0, 0, 1])
    # under loss a change stays "manoeuvring" until the follower's next received packet (here k = 6), even
    # beyond the 3-step window; a packet sent at the change's own step (k = 2) counts as having seen it
    rx = np.array([[1, 0, 0, 0, 0, 0, 1, 0], [1, 0, 1, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1, 1, 1]], bool)
    np.testing.assert_array_equal(E_.manoeuvring(change, 3, rx), [[0, 0, 1, 1, 1, 1, 0, 1],
                                                                   [0, 0, 1, 1, 1, 0, 0, 1],
                                                                   [0, 0, 1, 1, 1, 0, 0, 1]])
    t = np.arange(8) * 0.1
    received = np.array([0, 0, 1, 0, 0, 0, 1, 0], bool)
    np.testing.assert_allclose(E_.packet_age(t, received), [0, 0.1, 0, 0.1, 0.2, 0.3, 0, 0.1], atol=1e-15)
    np.testing.assert_array_equal(E_.before_packet(received), [0, 1, 0, 0, 0, 1, 0, 0])
    # 40 steps of 0.1 s are 4 s even where t_k - t_j is an ulp short: one lost packet is the 4-8 s bin
    t = np.arange(200) * 0.1
    assert t[81] - t[41] < 4.0 and E_.age_bins(np.array([t[81] - t[41]]))[0] == 1
    np.testing.assert_array_equal(E_.age_bins(np.array([0.0, 3.9, 4.0, 11.9, 12.0, 20.0, 1e3])), [0, 0, 1, 2, 3, 4, 4])
    assert [E_.age_label(n) for n, _, _ in E_.AGE_BINS] == ["0–4 s", "4–8 s", "8–12 s", "12–20 s", "> 20 s"]
    rmse, n = E_.pooled_rmse([1.0, 3.0, np.nan], [1, 3, 0])
    assert (rmse, n) == (pytest.approx(math.sqrt((1 + 27) / 4)), 4)
    assert math.isnan(E_.pooled_rmse([np.nan], [0])[0])


EST = ("ideal", "hold", "kf")


RUN = background(__file__, ("evaluate", "debug=tiny", "scenario=lawnmower", "evaluate.leader=drawn",
                            "scenario.duration_s=120", "scenario.lawnmower.leg_length_range=[40,60]",
                            "evaluate.episodes=3", "channel.loss_rate=0.3", f"evaluate.estimators=[{','.join(EST)}]",
                            "evaluate.save_timeseries=1", "hydra.run.dir=run"))


@pytest.fixture(scope="module")
def run() -> Path:
    """A real lawnmower run with drawn plans (manoeuvres within 120 s) and 30 % loss, through the CLI's code path,
    made beside the tests (conftest.Background)."""
    return RUN.result()[0] / "run"


def _load(run: Path) -> tuple[dict, pd.DataFrame]:
    metrics = pd.read_parquet(run / "metrics.parquet")
    metrics["estimator"], metrics["quantity"] = metrics["estimator"].astype(str), metrics["quantity"].astype(str)
    return json.loads((run / "summary.json").read_text()), metrics


def _worst(metrics: pd.DataFrame, est: str, metric: str) -> pd.Series:
    rows = metrics[(metrics["estimator"] == est) & (metrics["quantity"] == "x")]
    return rows.groupby("episode")[metric].agg(lambda v: np.max(v.to_numpy()))  # NaN propagates


def test_the_record_gives_what_the_timeseries_shows(run):
    """Episode 0's estimate RMSE, recomputed from the saved time series, is the table's."""
    _, metrics = _load(run)
    ts = pd.read_parquet(run / "timeseries.parquet")
    t0 = 20.0  # debug=tiny
    for est in ("hold", "kf"):
        leader = ts[(ts["estimator"] == est) & (ts["vehicle"] == 0)].sort_values("t")
        for v in (1, 2):
            f = ts[(ts["estimator"] == est) & (ts["vehicle"] == v)].sort_values("t")
            d = np.linalg.norm(f[["hat_x", "hat_y", "hat_z"]].to_numpy() - leader[["x", "y", "z"]].to_numpy(), axis=1)
            d = d[f["t"].to_numpy() >= t0 - 1e-9]
            row = metrics[(metrics["estimator"] == est) & (metrics["vehicle"] == v) & (metrics["episode"] == 0)]
            assert row["estimate_rmse_m"].iloc[0] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)
    assert (metrics.loc[metrics["estimator"] == "ideal", "estimate_max_m"] == 0).all()  # the true leader
    assert np.isfinite(metrics["position_rmse_manoeuvre_m"]).all()  # the legs are short: the leader turns


def test_summary_json_reduces_the_new_metrics_as_the_others(run):
    summary, metrics = _load(run)
    for est in EST:
        for c in stats.COMPARISON:
            if c.group == "formation":
                continue
            values = _worst(metrics, est, c.metric).to_numpy()
            got = summary["comparison"][est][c.name]
            assert got == summary["summary"][est][c.metric]
            if got is None:  # a link metric of an estimator that never uses the link
                assert est in stats.LINK_FREE and c.metric in stats.LINK_METRICS, (est, c.name)
                continue
            assert got["mean"] == pytest.approx(np.nanmean(values), rel=1e-12), (est, c.name)
            assert got["n"] + got["n_nan"] == len(values)
        for v in (1, 2):
            rows = metrics[(metrics["estimator"] == est) & (metrics["vehicle"] == v) & (metrics["quantity"] == "x")]
            entry = summary["followers"][est][f"UUV{v + 1}"]["estimate_rmse_m"]
            assert entry["mean"] == pytest.approx(rows["estimate_rmse_m"].mean(), rel=1e-12)


def test_paired_differences_are_per_episode_pairs(run):
    summary, metrics = _load(run)
    assert summary["paired"]["reference"] == "kf" and set(summary["paired"]["differences"]) == {"ideal", "hold"}
    for name in stats.PAIRED:
        c = stats.COLUMNS[name]
        kf = stats.episode_values(metrics, "kf", c.metric, c.quantities, c.over_quantities)
        hold = stats.episode_values(metrics, "hold", c.metric, c.quantities, c.over_quantities)
        diff = (hold - kf).to_numpy()
        got = summary["paired"]["differences"]["hold"][name]
        half = 4.302652729911275 * diff.std(ddof=1) / math.sqrt(3)  # t_{0.975, 2}
        assert got["mean"] == pytest.approx(diff.mean(), rel=1e-12)
        assert got["ci95"] == pytest.approx([diff.mean() - half, diff.mean() + half], rel=1e-9)
    assert stats.paired(metrics, ["hold", "ideal"]) == {}  # no kf: nothing to pair with


def test_estimate_by_age_is_pooled_over_episodes_and_followers(run):
    summary, metrics = _load(run)
    by_age = summary["estimate_by_age"]
    assert by_age["bins_s"] == [[0.0, 4.0], [4.0, 8.0], [8.0, 12.0], [12.0, 20.0], [20.0, None]]
    assert by_age["estimators"]["ideal"] is None  # never uses the link
    rows = metrics[(metrics["estimator"] == "kf") & (metrics["quantity"] == "x")]
    for name, _, _ in E_.AGE_BINS:
        n = rows[f"estimate_steps_age_{name}"].to_numpy()
        r = rows[f"estimate_rmse_age_{name}_m"].to_numpy()
        cell = by_age["estimators"]["kf"][name]
        assert cell["steps"] == n.sum()
        if n.sum():
            assert cell["rmse_m"] == pytest.approx(math.sqrt(np.nansum(n * r**2) / n.sum()), rel=1e-12)
    assert by_age["estimators"]["kf"]["4_8"]["steps"] > 0  # 30 % loss: single losses happen


@pytest.mark.parametrize("D", [0.0, 0.5, 3.2])
def test_age_of_information_under_bernoulli_loss_matches_the_closed_forms(D):
    """MATH §12.5: for period T, fixed delay D (``channel.delay_s``, a whole number of control steps here) and
    i.i.d. loss p the time-average AoI is D + T (1 + p) / (2 (1 - p)) and the mean peak D + T / (1 - p); both
    within 2 %. Without delay the streamed values equal the post-hoc definition on the record (the two loops
    agree on them: tests/test_backends.py); with it, the mean of the time series' ``aoi_s`` (its own
    computation, from the packets' arrival steps) equals the streamed mean."""
    from dataclasses import replace

    from conftest import short_config

    from uuvgrukf.config import ChannelConfig, EvaluateConfig, SimBackend, validate
    from uuvgrukf.stages import evaluate

    p, T = 0.3, 4.0
    cfg = short_config(1500.0, channel=ChannelConfig(loss_rate=p, delay_s=D),
                       evaluate=replace(EvaluateConfig(), episodes=8, estimators=["hold"], progress=False))
    cfg = replace(cfg, metrics=replace(cfg.metrics, t0_s=0.0))
    validate(cfg)
    runs = {be: evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=be)), show_progress=False)[0]
            for be in (SimBackend.numba,)}
    for rec in runs.values():
        m = rec.metrics
        assert abs(m["aoi_mean_s"].mean() / (D + T * (1 + p) / (2 * (1 - p))) - 1) < 0.02, m["aoi_mean_s"].mean()
        assert abs(m["aoi_peak_s"].mean() / (D + T / (1 - p)) - 1) < 0.02, m["aoi_peak_s"].mean()
        if D > 0:
            from uuvgrukf.stages.packets import packet_columns

            aoi = packet_columns(rec, np.arange(2))["aoi_s"].reshape(2, 3, -1)[:, 1:]  # (rows, followers, T)
            np.testing.assert_allclose(aoi.mean(-1) + cfg.scenario.dt / 2, m["aoi_mean_s"][:2], rtol=1e-12)
            continue
        received = np.moveaxis(rec.received & rec.broadcast[None, :, None], 1, 2)  # (B, F, T)
        d = np.zeros(received.shape)
        post = E_.estimate_metrics(rec.t, 0.0, np.zeros((*received.shape, 3)), d, received, np.zeros_like(received))
        for name in E_.AOI_METRICS:
            np.testing.assert_allclose(m[name], post[name], rtol=1e-12, err_msg=name)

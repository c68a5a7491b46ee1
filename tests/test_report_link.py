"""The single-run report's "Link" section (issue 18): link.csv from summary.json with the AoI closed forms of
MATH §12.5, the acoustic link budget against the realised loss per range bin, the AoI distribution; from real
debug=tiny runs (a quiet acoustic source, a bernoulli link with a 0.5-s delay) and on known answers."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import background
from matplotlib.image import imread

from uuvgrukf.config import ChannelConfig, ChannelKind, Fading
from uuvgrukf.kernels import acoustic
from uuvgrukf.report import link, tables
from uuvgrukf.report.document import fmt
from uuvgrukf.report.load import load_run, read_saved
from uuvgrukf.sim.link import budget

T, DELAY = 4.0, 0.5  # the broadcast period and the bernoulli run's channel.delay_s [s]


def _reported_run(*overrides: str):
    """A debug=tiny run (two episodes saved) in ``run`` and its report, made beside the tests (conftest.Background)."""
    return background(__file__, ("evaluate", "debug=tiny", "evaluate.save_timeseries=2", "hydra.run.dir=run",
                                 *overrides), ("report", "{cwd}/run"))


QUIET = _reported_run("channel=acoustic", "channel.source_level_db=95", "channel.fading=none",
                      "evaluate.estimators=[hold,kf]")
DELAYED = _reported_run(f"channel.delay_s={DELAY}", "evaluate.estimators=[ideal,hold,kf]")


@pytest.fixture(scope="module")
def quiet() -> Path:
    """channel=acoustic with a quiet source and no fading: PER 1/2 near 10 m, so the physics decides packets
    either way and a follower that strays loses them all."""
    return QUIET.result()[0] / "run"


@pytest.fixture(scope="module")
def delayed() -> Path:
    """channel=bernoulli (10 % loss) with channel.delay_s = 0.5 s; ideal never uses the link."""
    return DELAYED.result()[0] / "run"


def _png_drawn(path: Path) -> None:
    img = imread(path)
    assert img.ndim == 3 and min(img.shape[:2]) > 100 and float(img.std()) > 0, path


def test_link_csv_is_summary_json_with_the_closed_forms(delayed):
    summary = json.loads((delayed / "summary.json").read_text())
    table = pd.read_csv(delayed / "report" / "tables" / "link.csv")
    assert set(table["estimator"]) == {"hold", "kf"}  # ideal never uses the link: no row
    assert len(table) == 4 and set(table["follower"]) == {"UUV2", "UUV3"}
    for row in table.to_dict("records"):
        want = summary["link"][row["estimator"]][row["follower"]]
        for c in ("loss_rate", "delay_mean_s", "aoi_mean_s", "aoi_peak_s", "dropped"):
            assert row[c] == pytest.approx(want[c], rel=1e-12), c
        assert math.isnan(row["snr_mean_db"]) and math.isnan(row["range_mean_m"])  # null unless acoustic
        p = row["loss_rate"]
        assert 0 < p < 0.5
        assert row["aoi_mean_closed_s"] == pytest.approx(DELAY + T * (1 + p) / (2 * (1 - p)), rel=1e-12)
        assert row["aoi_peak_closed_s"] == pytest.approx(DELAY + T / (1 - p), rel=1e-12)
    # the D of the closed forms is the loop's: every fused packet of the saved episodes is used 0.5 s after its stamp
    ts = pd.read_parquet(delayed / "timeseries.parquet")
    fused = ts[ts["packet_fused"].astype(bool)]
    np.testing.assert_allclose(fused["packet_arrival_t"] - fused["t"], DELAY, atol=1e-9)
    assert len(fused) > 0


def test_the_report_states_the_delay_and_how_close_the_closed_forms_are(delayed):
    md = (delayed / "report" / "report.md").read_text()
    assert "fixed delay channel.delay_s = 0.5 s, used from D = 0.5 s after the stamp" in md
    assert "packets take time to arrive" in md  # a deviation from the paper's set-up
    section = md.split("## Link\n")[1].split("\n## ")[0]
    header = next(ln for ln in section.splitlines() if ln.startswith("| estimator | follower |"))
    assert header.startswith("| estimator | follower | realised loss rate | mean delay [s] | dropped | mean AoI [s] | "
                             "closed form [s] | mean peak AoI [s] | closed form [s] |")
    assert "SNR" not in header and "range" not in header  # null unless acoustic
    table = pd.read_csv(delayed / "report" / "tables" / "link.csv")
    got = re.search(r"the mean AoI within ([\d.]+) % and the mean peak within ([\d.]+) %", section)
    assert got, section
    for value, (m, c) in zip(got.groups(), (("aoi_mean_s", "aoi_mean_closed_s"), ("aoi_peak_s", "aoi_peak_closed_s")),
                             strict=True):
        rel = (table[m] / table[c] - 1).abs().max()
        assert value == fmt(100 * rel), (value, rel)
    assert not (delayed / "report" / "figures" / "link_budget.png").exists()  # not acoustic


def test_the_aoi_figure_shows_the_aoi_the_metrics_average(delayed):
    """The histogram of the saved episodes' aoi_s (+ dt/2, each step's middle) has the metrics' mean AoI of those
    episodes, exactly: the figure draws what the table reports."""
    run = load_run(delayed)
    ts = read_saved(run, link.COLUMNS)
    closed = {"UUV2": (1.0, 2.0), "UUV3": (3.0, 4.0)}
    plot = link.aoi_plot(ts, ["hold", "kf"], 20.0, 0.1, closed, {"UUV2": 0.1, "UUV3": 0.1})
    metrics = pd.read_parquet(delayed / "metrics.parquet")
    for v, (title, curves, marks) in zip((1, 2), plot.args["panels"], strict=True):
        assert title.startswith(f"UUV{v + 1}") and marks == closed[f"UUV{v + 1}"]
        (label, est, edges, density), = curves  # bernoulli: every estimator meets the same packets
        assert est is None and "every estimator" in label
        width = np.diff(edges)
        assert np.sum(density * width) == pytest.approx(1.0, rel=1e-12)
        mean = np.sum((edges[:-1] + width / 2) * density * width)
        want = metrics[(metrics.estimator == "kf") & (metrics.vehicle == v) & (metrics.quantity == "x")
                       & metrics.episode.isin(ts.episode.unique())]["aoi_mean_s"].mean()
        assert mean == pytest.approx(want, rel=1e-9)
    _png_drawn(delayed / "report" / "figures" / "aoi_distribution.png")


def test_the_acoustic_report_has_the_link_budget_and_the_loss_by_range(quiet):
    out = quiet / "report"
    md = (out / "report.md").read_text()
    section = md.split("## Link\n")[1].split("\n## ")[0]
    assert "### Acoustic link budget" in section and "(figures/link_budget.png)" in section
    assert "(figures/aoi_distribution.png)" in section and "No AoI closed form" in section
    assert "mean over the fading" not in section  # channel.fading=none: one curve
    for png in ("link_budget.png", "aoi_distribution.png"):
        _png_drawn(out / "figures" / png)
    summary = json.loads((quiet / "summary.json").read_text())
    table = pd.read_csv(out / "tables" / "link.csv")
    assert table["aoi_mean_closed_s"].isna().all()
    for row in table.to_dict("records"):
        want = summary["link"][row["estimator"]][row["follower"]]
        assert row["snr_mean_db"] == pytest.approx(want["snr_mean_db"], rel=1e-12)
        assert row["range_mean_m"] == pytest.approx(want["range_mean_m"], rel=1e-12)
    # per estimator, the range bins count every packet of the saved episodes once, with what it lost
    ts = pd.read_parquet(quiet / "timeseries.parquet")
    by = pd.read_csv(out / "tables" / "link_by_range.csv")
    cfg = ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.0, source_level_db=95.0, fading=Fading.none)
    b = budget(cfg)
    for est in ("hold", "kf"):
        pk = ts[(ts.estimator == est) & (ts.vehicle > 0) & ts.broadcast]
        mine = by[by.estimator == est]
        assert mine["packets"].sum() == len(pk) == 2 * 15 * 2  # 2 episodes, 15 broadcasts, 2 followers
        assert mine["lost"].sum() == (~pk["received"]).sum()
        assert ((mine["ci_low"] <= mine["loss"]) & (mine["loss"] <= mine["ci_high"])).all()
        for r in mine.to_dict("records"):  # the formula at each packet's own range, computed here from the kernels
            d = pk["packet_range_m"].to_numpy()
            d = d[(d >= r["range_low_m"]) & (d < r["range_high_m"])]
            snr = acoustic.snr_db(b.source_level_db, d, b.frequency_khz, b.spreading, b.shipping, b.wind_mps,
                                  b.bandwidth_hz)
            per = acoustic.per_from_snr(snr, b.bandwidth_hz, b.bitrate_bps, b.n_bytes, b.modulation)
            assert d.size == r["packets"] and r["expected_loss"] == pytest.approx(per.mean(), rel=1e-12)
    # a follower that strays loses more: per estimator the farthest bin loses at least what the nearest does
    for _, g in by.groupby("estimator"):
        g = g.sort_values("range_mean_m")
        assert len(g) >= 2 and g["loss"].iloc[-1] >= g["loss"].iloc[0], g


def test_the_budget_curves_are_the_closed_forms():
    """Without fading the curve is the PER of the budget's SNR; with Rician fading its average matches a
    Monte Carlo drawn here (its own generator) within 4 sigma; the named crossings sit where the PER is the level."""
    ch = ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.0, fading=Fading.none)
    b = budget(ch)
    r = np.geomspace(1.0, 1e4, 50)
    model = link.LossModel(ch)
    snr = acoustic.snr_db(b.source_level_db, r, b.frequency_khz, b.spreading, b.shipping, b.wind_mps, b.bandwidth_hz)
    np.testing.assert_allclose(model.loss(r), acoustic.per_from_snr(snr, b.bandwidth_hz, b.bitrate_bps, b.n_bytes,
                                                                    b.modulation), rtol=0, atol=1e-15)
    assert not model.faded and np.array_equal(model.expected(r), model.loss(r))
    for level in link.PER_LEVELS:
        x = model.crossing(level)
        assert 1.0 < x < 1e6 and model.loss(np.array([x * (1 + 1e-8)]))[0] >= level > model.loss(
            np.array([x * (1 - 1e-8)]))[0]
    assert model.crossing(0.5, hi=100.0) is None  # the default modem never reaches it at 100 m

    rician = link.LossModel(replace(ch, fading=Fading.rician, rician_k=2.0, loss_rate=0.2))
    near = np.array([model.crossing(0.01), model.crossing(0.5)])
    rng = np.random.default_rng(7)
    h2 = acoustic.rician_power(2.0, rng.standard_normal(40_000), rng.standard_normal(40_000))
    snr = acoustic.snr_db(b.source_level_db, near, b.frequency_khz, b.spreading, b.shipping, b.wind_mps,
                          b.bandwidth_hz)
    per = acoustic.per_from_snr(acoustic.faded_snr_db(snr[:, None], h2), b.bandwidth_hz, b.bitrate_bps, b.n_bytes,
                                b.modulation)
    want = 1 - (1 - per.mean(1)) * (1 - 0.2)  # with the burst layer's stationary loss, independent
    sigma = 0.8 * per.std(1) / np.sqrt(link.MC_DRAWS)
    assert (np.abs(rician.expected(near) - want) < 4 * sigma + 1e-3).all(), (rician.expected(near), want)
    assert rician.expected(near)[0] > rician.loss(near)[0]  # fading loses packets where the mean SNR would not


def test_the_closed_forms_and_the_rounding_of_the_delay():
    # MATH §12.5's check values: T = 4 s, D = 0.5 s: 2.5 / 4.5 s at p = 0, 3.5 / 5.5 s at p = 0.2
    assert link.aoi_closed_forms(0.0, 4.0, 0.5) == pytest.approx((2.5, 4.5))
    assert link.aoi_closed_forms(0.2, 4.0, 0.5) == pytest.approx((3.5, 5.5))
    # rounded up to the control step, as the loop fuses a packet
    for delay, want in ((0.0, 0.0), (0.5, 0.5), (0.45, 0.5), (0.51, 0.6), (0.5 + 1e-12, 0.5)):
        assert link.used_delay_s(delay, 0.1) == pytest.approx(want, abs=1e-12), delay
    lo, hi = link.wilson(np.array([0, 5, 10]), np.array([10, 10, 10]))
    assert lo[0] == 0 and hi[-1] == 1 and lo[1] < 0.5 < hi[1] and hi[1] - 0.5 == pytest.approx(0.5 - lo[1])


def test_the_link_table_leaves_out_link_free_estimators_and_unknown_closed_forms():
    summary = {"link": {"ideal": {"UUV2": {"loss_rate": 0.1}},
                        "kf": {"UUV2": {"loss_rate": 0.25, "delay_mean_s": 0.0, "aoi_mean_s": 3.4, "aoi_peak_s": 5.4,
                                        "dropped": 0, "snr_mean_db": None, "range_mean_m": None},
                               "UUV3": {"loss_rate": 1.0, "delay_mean_s": None, "aoi_mean_s": 40.0,
                                        "aoi_peak_s": None, "dropped": 0, "snr_mean_db": None,
                                        "range_mean_m": None}}}}
    frame = tables.link_frame(summary, lambda p: link.aoi_closed_forms(p, 4.0, 0.0))
    assert frame["estimator"].tolist() == ["kf", "kf"]
    assert frame.loc[0, "aoi_mean_closed_s"] == pytest.approx(4 * 1.25 / 1.5)
    assert np.isnan(frame.loc[1, "aoi_mean_closed_s"])  # every packet lost: no closed form
    headers = tables.link_table(summary).headers()
    assert "closed form [s]" not in headers and "mean packet SNR [dB]" not in headers  # not i.i.d., not acoustic
    assert tables.link_frame(summary, None, ["hold"]).empty

"""The shared medium's report (uuvgrukf.report.medium, medium_sweep; issue 19): the timeline's recomputed timing
causes are the loop's own, the causes and relay shares of the report are the run's, the ALOHA closed form, relay
on against off paired per episode, and both reports end to end."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import background, short_config

from uuvgrukf import api
from uuvgrukf.config import ChannelConfig, ChannelKind, EvaluateConfig, MacKind, validate
from uuvgrukf.kernels.channel import broadcast_steps
from uuvgrukf.report import medium as M
from uuvgrukf.report import medium_sweep as MS
from uuvgrukf.report.load import discover, load_run, read_saved
from uuvgrukf.report.sweep import job_value
from uuvgrukf.sim import medium
from uuvgrukf.stages import evaluate, packets

PSK = dict(kind=ChannelKind.acoustic, loss_rate=0.0, bitrate_bps=5300.0, bandwidth_hz=5000.0, preamble_s=0.3,
           header_bytes=0, processing_s=0.0)  # conf/channel/micromodem_psk.yaml: T_tx = 0.348 s, many collisions
BASE = ["debug=tiny", "scenario.duration_s=600", "evaluate.episodes=6", "evaluate.save_timeseries=6",
        "evaluate.estimators=[hold,kf]", "evaluate.progress=false"]
RUNS = {"psk_aloha": ["channel=micromodem_psk", "channel.mac=aloha"],
        "tdma_off": ["channel.loss_rate=0.3", "channel.mac=tdma", "channel.relay=false"],
        "tdma_on": ["channel.loss_rate=0.3", "channel.mac=tdma", "channel.relay=true"]}


RUNS_JOB = background(__file__, *(("evaluate", *BASE, *extra, f"hydra.run.dir={{cwd}}/{name}")
                                  for name, extra in RUNS.items()))


@pytest.fixture(scope="module")
def runs() -> dict[str, Path]:
    """Three short runs (6 episodes x 600 s, every episode saved): ALOHA on the PSK modem, TDMA with i.i.d. loss
    0.3 on every link without and with relay; made beside the tests (conftest.Background)."""
    root = RUNS_JOB.result()[0]
    return {name: root / name for name in RUNS}


def test_the_recomputed_timing_causes_are_the_loops_on_every_link():
    """Every packet of every link and frame: the loop's collision and deafness (Record.medium) are exactly what
    the report recomputes from the redrawn offsets and the positions at the broadcast instants, and nothing else
    is (channel losses are not timing); the case is not empty."""
    cfg = short_config(200.0, channel=ChannelConfig(mac=MacKind.aloha, **PSK),
                       evaluate=replace(EvaluateConfig(), episodes=3, estimators=["hold", "kf"], progress=False))
    validate(cfg)
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    E, N = 3, 3
    bsteps = np.flatnonzero(broadcast_steps(rec.t.size, cfg.scenario.dt, cfg.channel.broadcast_period_s))
    timing = 0
    for row in range(rec.eta.shape[0]):  # estimator-major: row = s E + e
        e = row % E
        got = M.timing_causes(cfg, M.episode_offsets(cfg, e, N), rec.eta[row][bsteps, :, :3])
        loop = rec.medium["pair_cause"][row]
        want = np.where(np.isin(loop, (medium.COLLISION, medium.DEAF)), loop, medium.OK)
        np.testing.assert_array_equal(got, want)
        timing += int((want != medium.OK).sum())
    assert timing > 200
    np.testing.assert_array_equal(M.episode_offsets(cfg, 1, N), packets.draw_medium(cfg, 3, N)["offsets"][1])


def test_the_timeline_frame_agrees_with_the_recorded_causes(runs):
    run = load_run(runs["psk_aloha"])
    cfg, _ = M.config_of(run)
    ts = read_saved(run, (*M.TIMELINE_COLUMNS, "packet_range_m"))
    for _, g in ts.groupby(["episode", "estimator"]):
        pos, fol = M.positions(g, 3)
        # the saved positions at a broadcast instant are the loop's: the leader's range to each follower
        rng = np.linalg.norm(pos[:, 1:] - pos[:, :1], axis=-1).ravel()
        np.testing.assert_allclose(rng, fol["packet_range_m"].to_numpy(float), rtol=1e-12)
        frame, counts = M.frame_timeline(cfg, g, 20.0, "aloha")
        assert counts["mismatches"] == 0 and counts["timing_frames"] > 0
        m = counts["frame"]
        assert fol["t"].unique()[m] >= 20.0  # after t0, with a timing loss at a follower
        assert np.isin(frame.cause[:, 1:], M.TIMING).any()
        tau = cfg.channel.airtime_s
        np.testing.assert_allclose(frame.rx[..., 1] - frame.rx[..., 0], tau)
        assert frame.tx.shape == (9, 4) and frame.tx[:, 3].sum() == 3  # frames m - 1, m, m + 1; three vehicles


def test_causes_and_relay_shares_are_the_runs(runs):
    """The report's counts (summary.json) equal the time series' per packet, where a relayed state's direct
    packet takes its recomputed cause (the time series leaves it empty); the relay share is the relayed packets'
    share of those received, and without relay what is lost directly is the information lost."""
    for name in ("psk_aloha", "tdma_on"):
        run = load_run(runs[name])
        cfg, _ = M.config_of(run)
        frame = M.cause_frame(run, ["hold", "kf"])
        ts = read_saved(run, M.TIMELINE_COLUMNS + ("received",))
        direct = M.direct_cause(cfg, ts)
        pk = ts[ts["broadcast"].astype(bool) & (ts["vehicle"] > 0)]
        assert set(direct.index) == set(pk.index) and len(direct) == len(pk)
        relayed = pk["packet_relayed"].astype(bool)
        assert (direct[relayed.index[relayed]] != "").all()  # a relayed state: its direct packet was lost
        assert (direct[relayed.index[~relayed]] == pk.loc[~relayed, "packet_lost_cause"].astype(str)).all()
        P = int(broadcast_steps(run.summary["steps"], run.summary["dt"], 4.0).sum())
        assert (frame["packets"] == 6 * P).all() and len(frame) == 4
        for r in frame.to_dict("records"):
            g = pk[(pk["estimator"] == r["estimator"]) & (pk["vehicle"] == int(r["follower"][3:]) - 1)]
            for c in M.CAUSES:
                assert r[f"lost_{c}"] == int((direct[g.index] == c).sum()), (name, c)
            got = g["received"].astype(bool)
            assert r["relay_share"] == pytest.approx(g["packet_relayed"].astype(bool)[got].mean(), abs=1e-12)
            assert r["leader_info_loss"] == pytest.approx(1 - got.mean(), abs=1e-12)
            assert r["realised_loss_rate_mean"] == pytest.approx(1 - got.mean(), abs=1e-12)
            if name == "psk_aloha":  # no relay: every direct loss is information lost
                assert sum(r[f"lost_{c}"] for c in M.CAUSES) == round(r["leader_info_loss"] * r["packets"])
                assert r["relay_share"] == 0 and r["lost_collision"] + r["lost_deaf"] > 0
            else:  # TDMA by the rule: only the links' own loss
                assert r["lost_collision"] == r["lost_deaf"] == 0 and r["lost_channel"] > 0


def test_the_aloha_closed_form_and_the_mac_texts(runs):
    """1 - (1 - 2 tau/T)^(n - 1) against a Monte Carlo of uniform starts on the frame's circle with propagation
    delays, and the textbook exponential as its small-tau limit; the texts name the run's numbers."""
    rng = np.random.default_rng(1)
    n, tau, T = 4, 0.35, 4.0
    s = rng.uniform(0, T, (400_000, n))
    s[:, 0] = 0.0
    delay = rng.uniform(0, 0.6, (1, n))  # arrival offsets at one receiver (vehicle n - 1, its own delay 0)
    delay[0, -1] = 0.0
    a = s + delay
    gap = np.abs((a[:, 1:] - a[:, :1] + T / 2) % T - T / 2)  # circular distance to the leader's arrival
    mc = (gap < tau).any(1).mean()
    assert abs(mc - M.aloha_timing_loss(n, tau, T)) < 4 * np.sqrt(mc * (1 - mc) / s.shape[0])
    assert abs(M.aloha_timing_loss(n, 1e-4, T) - medium.expected_aloha_loss(n, 1e-4, T)) < 1e-8
    aloha = load_run(runs["psk_aloha"])
    cfg, _ = M.config_of(aloha)
    text = M.mac_text(cfg, M.cause_frame(aloha, ["hold", "kf"]))
    assert f"= {M.fmt(M.aloha_timing_loss(3, cfg.channel.airtime_s, 4.0))}" in text and "Wilson" in text
    tdma = load_run(runs["tdma_on"])
    cfg, _ = M.config_of(tdma)
    text = M.mac_text(cfg, M.cause_frame(tdma, ["kf"]))
    rule = medium.slot_rule_s(cfg.channel.airtime_s, 10.0, 1500.0, cfg.channel.guard_s)
    assert f"3 slots of {M.fmt(rule)} s" in text and "none of the leader's packets was lost" in text


def test_relay_on_against_off_is_paired_per_episode(runs):
    """The pair is the two TDMA runs; each difference is relay on - off of the same episode; UUV2 gets the
    leader's state relayed by UUV3, whose own slot comes after its decode, and UUV3 gets nothing (its relay's slot
    starts before the decode ends): its AoI difference is exactly 0, UUV2's information loss drops."""
    entries = [({"job": j.path.name}, j) for j in discover([runs["tdma_off"], runs["tdma_on"], runs["psk_aloha"]])]
    pairs = MS.pairs([r for _, r in entries])
    assert [(a.path.name, b.path.name) for a, b in pairs] == [("tdma_off", "tdma_on")]
    frame = MS.paired_frame(entries, job_value)
    assert set(frame["follower"]) == {"worst", "UUV2", "UUV3"} and set(frame["estimator"]) == {"hold", "kf"}
    off, on = pairs[0]
    for r in frame.to_dict("records"):
        f = None if r["follower"] == "worst" else int(r["follower"][3:]) - 1
        for m in MS.PAIRED_METRICS:
            d = MS.per_episode(on, r["estimator"], m, f) - MS.per_episode(off, r["estimator"], m, f)
            assert r[f"diff_{m}_mean"] == pytest.approx(d.mean(), abs=1e-12) and r[f"diff_{m}_n"] == 6
    uuv3 = frame[frame["follower"] == "UUV3"]
    assert (uuv3["diff_aoi_mean_s_mean"] == 0).all() and (uuv3["verdict"] == "even").all()
    uuv2 = frame[frame["follower"] == "UUV2"]
    assert (uuv2["diff_realised_loss_rate_ci_high"] < 0).all()
    assert uuv2["verdict"].str.startswith("pays").all()


@pytest.mark.parametrize(("diffs", "want"), [
    ({"estimate_rmse_m": (-2.0, -3.0, -1.0), "aoi_mean_s": (1.0, 0.5, 1.5)}, "pays (estimate RMSE)"),
    ({"estimate_rmse_m": (1.0, 0.5, 1.5), "aoi_mean_s": (-1.0, -2.0, -0.5)}, "costs (estimate RMSE)"),
    ({"estimate_rmse_m": (-1.0, -2.0, 0.5), "aoi_mean_s": (-1.0, -2.0, -0.5)}, "pays (mean AoI)"),
    ({"estimate_rmse_m": (-1.0, -2.0, 0.5), "aoi_mean_s": (-1.0, -2.0, 0.5)}, "even"),
])
def test_the_relay_verdict_follows_the_intervals(diffs, want):
    row = {}
    for m, (mean, lo, hi) in diffs.items():
        row |= {f"diff_{m}_mean": mean, f"diff_{m}_ci_low": lo, f"diff_{m}_ci_high": hi, f"diff_{m}_worst": hi,
                f"diff_{m}_n": 5, f"diff_{m}_n_nan": 0}
    assert MS.verdict(row) == want


def test_pairing_ignores_bookkeeping_and_nothing_else():
    cfg = {"seed": 0, "threads": 2, "channel": {"mac": "tdma", "relay": False},
           "evaluate": {"episodes": 3, "progress": True, "estimators": ["kf"]}}
    same = {**cfg, "threads": 1, "channel": {"mac": "tdma", "relay": True},
            "evaluate": {"episodes": 3, "progress": False, "estimators": ["kf", "hold"]}}
    assert MS.pair_key(cfg) == MS.pair_key(same)
    for other in ({**same, "seed": 1}, {**same, "evaluate": {"episodes": 4}},
                  {**same, "channel": {"mac": "aloha", "relay": True}}):
        assert MS.pair_key(cfg) != MS.pair_key(other)


def test_both_reports_show_the_shared_medium(runs, tmp_path):
    single = api.report(runs["psk_aloha"], out=tmp_path / "single")
    text = (single / "report.md").read_text()
    assert "### Shared medium (channel.mac=aloha)" in text and "shared half-duplex medium" in text
    assert (single / "figures" / "medium_timeline.png").is_file()
    table = pd.read_csv(single / "tables" / "medium.csv")
    assert list(table["follower"]) == ["UUV2", "UUV3"] * 2 and (table["lost_collision"] > 0).all()
    sweep = api.report([runs["tdma_off"], runs["tdma_on"]], out=tmp_path / "sweep")
    text = (sweep / "report.md").read_text()
    assert "## The shared medium: where relay pays" in text and "Where each estimator breaks" not in text
    paired = pd.read_csv(sweep / "tables" / "medium_relay.csv")
    assert len(paired) == 6 and set(paired["verdict"]) <= {"pays (estimate RMSE)", "pays (mean AoI)", "even"}
    assert (sweep / "figures" / "medium_relay_aoi_mean_s_spiral.png").is_file()
    assert (sweep / "figures" / "medium_timeline.png").is_file()

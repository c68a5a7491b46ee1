"""``channel=acoustic`` in the loop (uuvgrukf.sim.link): reception decided per packet from the range at transmit
time; the realised loss is the budget's PER, both backends decide alike, a far follower loses more."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.config import ChannelConfig, ChannelKind, EvaluateConfig, Fading, SimBackend, validate
from uuvgrukf.kernels import acoustic
from uuvgrukf.sim.link import budget
from uuvgrukf.stages import evaluate

# a quiet source: PER about 1/2 at the paper's 10-m spacing, so the physics decides many packets either way
QUIET = ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.0, source_level_db=95.0)


def run(channel: ChannelConfig, duration: float = 600.0, episodes: int = 3, backend=SimBackend.numba,
        names=("ideal",), **groups):
    cfg = short_config(duration, channel=channel, evaluate=replace(EvaluateConfig(), episodes=episodes,
                                                                    estimators=list(names), progress=False),
                       **groups)
    cfg = replace(cfg, sim=replace(cfg.sim, backend=backend))
    validate(cfg)
    return cfg, evaluate.simulate(cfg, show_progress=False)[0]


def per_of(cfg, snr_db: np.ndarray) -> np.ndarray:
    b = budget(cfg.channel)
    return acoustic.per_from_snr(snr_db, b.bandwidth_hz, b.bitrate_bps, b.n_bytes, b.modulation)


def within_99(lost: int, p: np.ndarray) -> bool:
    """The number of packets lost against independent Bernoulli(p_i) losses: the 99 % normal interval."""
    return abs(lost - p.sum()) < 2.576 * np.sqrt((p * (1 - p)).sum()) + 1


@pytest.mark.parametrize("fading", [Fading.none, Fading.rician])
def test_the_realised_loss_is_the_budgets_per_within_its_99_percent_interval(fading):
    """Every packet's PER from its own range (recorded at transmit time). Without fading the packet's SNR is the
    budget's at that range and the number lost lies in the 99 % interval of the sum of Bernoulli(PER) losses.
    With Rician fading the check is split in its two independent parts, so that neither rests on one lucky draw
    of the other: given each packet's faded SNR (recorded) the losses are Bernoulli(PER(SNR)) (99 % interval);
    and the recorded fades |h|^2 = 10^((SNR - budget) / 10) have the mean 1 and variance (2K + 1)/(K + 1)^2 of
    a Monte-Carlo of the formula in this test (its own draws), within 99 % intervals."""
    cfg, rec = run(replace(QUIET, fading=fading))
    d, rx, snr = rec.link["range_m"], rec.link["received"], rec.link["snr_db"]
    b = budget(cfg.channel)
    mean_snr = acoustic.snr_db(b.source_level_db, d, b.frequency_khz, b.spreading, b.shipping, b.wind_mps,
                               b.bandwidth_hz)
    p = per_of(cfg, snr)
    assert rx.size >= 800 and 0.1 < p.mean() < 0.9, (rx.size, p.mean())
    assert within_99((~rx).sum(), p), ((~rx).sum(), p.sum())
    if fading is Fading.none:
        np.testing.assert_allclose(snr, mean_snr, rtol=0, atol=1e-9)
    else:
        h2 = 10.0 ** ((snr - mean_snr) / 10.0)
        rng = np.random.default_rng(2024)
        mc = acoustic.rician_power(cfg.channel.rician_k, rng.standard_normal(200_000), rng.standard_normal(200_000))
        n = h2.size
        assert abs(h2.mean() - mc.mean()) < 2.576 * mc.std() / np.sqrt(n), (h2.mean(), mc.mean())
        assert abs(h2.var() - mc.var()) < 2.576 * np.std((mc - mc.mean()) ** 2) / np.sqrt(n), (h2.var(), mc.var())
        assert np.allclose(mc.var(), 21 / 121, rtol=0.02)  # the formula's own variance at K = 10
    np.testing.assert_allclose(rec.metrics["realised_loss_rate"], (~rx).mean(1))


def test_both_backends_decide_every_packet_alike():
    _, fast = run(QUIET, duration=120.0, episodes=2, names=("hold", "kf"))
    _, ref = run(QUIET, duration=120.0, episodes=2, names=("hold", "kf"), backend=SimBackend.numpy)
    np.testing.assert_array_equal(fast.link["received"], ref.link["received"])
    np.testing.assert_allclose(fast.link["range_m"], ref.link["range_m"], rtol=1e-12)
    np.testing.assert_array_equal(fast.received, ref.received)
    np.testing.assert_allclose(fast.eta, ref.eta, rtol=0, atol=1e-9)
    lost = ~fast.link["received"]
    assert lost.any() and (~lost).any()
    # the estimators' rows meet the same draws but not the same geometry: their decisions may differ
    assert fast.link["received"].shape == (4, 30, 2)


def test_summary_json_reports_the_link_per_estimator_and_follower(tmp_path):
    import json

    cfg = short_config(80.0, channel=QUIET, evaluate=replace(EvaluateConfig(), episodes=2,
                                                             estimators=["hold", "kf"], progress=False,
                                                             chunk_episodes=1))
    validate(cfg)
    evaluate.run_evaluate(cfg, tmp_path / "run")
    link = json.loads((tmp_path / "run" / "summary.json").read_text())["link"]
    assert set(link) == {"hold", "kf"} and set(link["kf"]) == {"UUV2", "UUV3"}
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    from uuvgrukf.report import run_report

    md = run_report([tmp_path / "run"]).read_text()
    assert "- channel: acoustic link budget" in md and "\n## Link\n" in md
    assert (tmp_path / "run" / "report" / "tables" / "link.csv").read_text().count("\n") == 5  # header + 4 rows
    for s, name in enumerate(("hold", "kf")):  # rows: hold episodes 0-1, then kf episodes 0-1
        for f in range(2):
            got, rows = link[name][f"UUV{f + 2}"], slice(2 * s, 2 * s + 2)
            assert got["loss_rate"] == pytest.approx(1 - rec.link["received"][rows, :, f].mean(), abs=1e-12)
            assert got["snr_mean_db"] == pytest.approx(rec.link["snr_db"][rows, :, f].mean(), rel=1e-12)
            assert got["range_mean_m"] == pytest.approx(rec.link["range_m"][rows, :, f].mean(), rel=1e-12)
            rx = rec.packets["received"][rows, :, f]
            delay = rec.packets["delay_s"][rows, :, f]
            assert got["delay_mean_s"] == (pytest.approx(delay[rx].mean(), rel=1e-12) if rx.any() else None)
            # T_tx + d/c + T_proc at the range at transmit time
            b = budget(cfg.channel)
            np.testing.assert_allclose(delay, b.airtime_s + rec.link["range_m"][rows, :, f] / 1500.0 + 0.05,
                                       rtol=1e-12)
            assert got["aoi_mean_s"] == pytest.approx(rec.metrics["aoi_mean_s"][rows, f].mean(), rel=1e-12)
            assert got["dropped"] == 0 and got["in_flight_at_end"] == 0


def test_a_chunk_of_episodes_decides_what_one_batch_does():
    cfg = short_config(120.0, channel=QUIET, evaluate=replace(EvaluateConfig(), episodes=4, estimators=["kf"],
                                                              progress=False))
    validate(cfg)
    whole = evaluate.simulate(cfg, show_progress=False)[0]
    part = evaluate.simulate(cfg, show_progress=False, episodes=range(2, 4))[0]
    np.testing.assert_array_equal(part.link["received"], whole.link["received"][2:4])


def test_a_follower_started_3_km_away_loses_nearly_every_packet_until_it_closes_in():
    """UUV2 starts 3 km astern (SL 150 dB: the budget's PER is 1/2 near 1.7 km); it loses the packets sent while it
    is far, and its realised loss per range bin falls with the range."""
    channel = ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.0, source_level_db=150.0)
    base = short_config(600.0)
    init = [list(base.scenario.followers_init[0]), list(base.scenario.followers_init[1])]
    init[0][0] = -3000.0
    _, rec = run(channel, episodes=2, names=("kf",),
                   scenario=replace(base.scenario, followers_init=init))
    d, rx = rec.link["range_m"][:, :, 0], rec.link["received"][:, :, 0]
    assert d[:, 0].min() > 2900 and d[:, -1].max() < 50  # it closed in
    loss = {lo: 1 - rx[(d >= lo) & (d < hi)].mean() for lo, hi in ((2500, 1e9), (1500, 2500), (0, 1500))}
    assert loss[2500] > 0.95 and loss[0] < 0.05, loss
    assert loss[2500] >= loss[1500] >= loss[0], loss
    assert rec.link["received"][:, :, 1].mean() > 0.95  # UUV3, at its slot, hears nearly everything

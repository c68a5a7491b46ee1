"""The lossy acoustic link as evaluate draws and uses it (DESIGN §3 randomness, §4 step 2, §8; MATH §5, A12).

The kernels are tested in ``test_channel.py``; here: config -> ``draw_channel`` -> masks shared by every
estimator of one ``simulate`` run, realised statistics over many episodes, and common random numbers.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.config import ChannelConfig, ChannelKind, Config, EvaluateConfig, KalmanConfig, validate
from uuvgrukf.errors import UserError
from uuvgrukf.stages import evaluate
from uuvgrukf.state import expand_groups

ALL = ["ideal", "hold", "kf", "gru", "gru_kf"]
NOISE = [0.1, 0.005, 0.01, 0.001]


def config(duration: float = 1500.0, names=("ideal",), episodes: int = 1, seed: int = 0, **ch) -> Config:
    cfg = short_config(
        duration,
        channel=replace(ChannelConfig(), **ch),
        evaluate=replace(EvaluateConfig(), episodes=episodes, estimators=list(names), progress=False),
    )
    cfg = replace(cfg, seed=seed)
    validate(cfg)
    return cfg


class LastSamplePredictor:
    """Test-only LeaderPredictor: the last sample of the history (a zero-order hold at the GRU's place)."""

    history_length = 3
    r_gru = expand_groups(KalmanConfig().r_gru_floor)

    def predict(self, histories: np.ndarray) -> np.ndarray:
        return histories[:, -1].copy()


def simulate(cfg: Config):
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(evaluate, "load_predictor_for", lambda _cfg: LastSamplePredictor())
        return evaluate.simulate(cfg, show_progress=False)


def lost_packets(cfg: Config, E: int, F: int = 2) -> np.ndarray:
    """(E, M, F) losses per broadcast, from the masks evaluate draws."""
    broadcast, received, _ = evaluate.draw_channel(cfg, E, F)
    return ~received[:, broadcast]


def burst_lengths(lost: np.ndarray) -> np.ndarray:
    """Runs of consecutive losses along the packet axis, those cut by the end of the run left out."""
    seq = np.moveaxis(lost, 1, -1).reshape(-1, lost.shape[1]).astype(np.int8)
    d = np.diff(np.pad(seq, ((0, 0), (1, 1))), axis=1)
    starts, ends = np.nonzero(d == 1), np.nonzero(d == -1)
    complete = ends[1] < lost.shape[1]
    return (ends[1] - starts[1])[complete]


@pytest.fixture(scope="module")
def stacked_run():
    cfg = config(60.0, names=ALL, episodes=3, loss_rate=0.3)
    cfg = replace(cfg, metrics=replace(cfg.metrics, t0_s=20.0))  # metrics need samples after t0
    rec, names, E = simulate(cfg)
    return cfg, rec, names, E


def test_every_estimator_sees_the_same_masks_and_the_same_leader(stacked_run):
    cfg, rec, names, E = stacked_run
    broadcast, received, _ = evaluate.draw_channel(cfg, E, 2)
    np.testing.assert_array_equal(rec.broadcast, broadcast)
    for s, name in enumerate(names):
        block = slice(s * E, (s + 1) * E)
        np.testing.assert_array_equal(rec.received[block], received, err_msg=name)
        np.testing.assert_array_equal(rec.eta[block, :, 0], rec.eta[:E, :, 0], err_msg=name)  # one leader
        np.testing.assert_array_equal(rec.eta_dot[block, :, 0], rec.eta_dot[:E, :, 0], err_msg=name)
    assert not rec.received[:, ~rec.broadcast].any()
    lost = ~received[:, broadcast]
    assert lost.any() and (~lost).any()
    assert (lost[..., 0] != lost[..., 1]).any()  # one loss draw per follower link
    assert (lost[0] != lost[1]).any()  # and per episode


def test_metrics_report_the_realised_loss_rate_of_the_shared_masks(stacked_run):
    cfg, rec, names, E = stacked_run
    table = evaluate.metrics_table(cfg, rec, names, E)
    lost = lost_packets(cfg, E)
    expected = lost.mean(axis=1)  # (E, F)
    per = table.groupby(["estimator", "episode", "vehicle"], observed=True)["realised_loss_rate"].agg(["min", "max"])
    assert (per["min"] == per["max"]).all()  # one value per (estimator, episode, follower)
    for name in names:
        got = per.loc[name, "min"].unstack("vehicle").to_numpy()  # (E, F)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=name)


def test_bernoulli_realised_loss_within_binomial_bounds_over_episodes():
    p, E = 0.1, 300
    lost = lost_packets(config(loss_rate=p), E)  # 1500 s: M = 376 packets per link (t = 0, 4, ..., 1500)
    M = lost.shape[1]
    assert lost.shape == (E, M, 2) and M >= 375
    assert abs(lost.mean() - p) < 4 * np.sqrt(p * (1 - p) / lost.size)
    per_link = lost.mean(axis=1)  # realised rate per (episode, follower): binomial(M, p) / M
    sd = np.sqrt(p * (1 - p) / M)
    assert 0.85 * sd < per_link.std() < 1.15 * sd
    assert abs(np.corrcoef(per_link[:, 0], per_link[:, 1])[0, 1]) < 0.2  # independent links
    prev = lost[:, :-1]
    assert abs(lost[:, 1:][prev].mean() - p) < 4 * np.sqrt(p * (1 - p) / prev.sum())  # memoryless


def test_changing_the_loss_rate_changes_only_the_losses():
    E = 40
    lo, hi = config(loss_rate=0.05, noise=NOISE), config(loss_rate=0.25, noise=NOISE)
    b_lo, r_lo, n_lo = evaluate.draw_channel(lo, E, 2)
    b_hi, r_hi, n_hi = evaluate.draw_channel(hi, E, 2)
    np.testing.assert_array_equal(b_lo, b_hi)
    np.testing.assert_array_equal(n_lo, n_hi)  # the positioning noise is its own stream
    lost_lo, lost_hi = ~r_lo[:, b_lo], ~r_hi[:, b_hi]
    assert np.all(lost_hi[lost_lo])  # common random numbers: lower-rate losses are a subset
    assert lost_lo.sum() < lost_hi.sum()
    other_seed = replace(lo, seed=1)
    assert not np.array_equal(lost_packets(other_seed, E), lost_lo)  # the seed does reach the channel
    # and the rollout: same initial states, same leader, same ideal followers
    runs = [simulate(replace(c, scenario=replace(c.scenario, duration_s=40.0),
                             evaluate=replace(c.evaluate, estimators=["ideal", "hold"], episodes=2)))
            for c in (lo, hi)]
    (rec_lo, _, E2), (rec_hi, _, _) = runs
    np.testing.assert_array_equal(rec_lo.eta[:, 0], rec_hi.eta[:, 0])
    np.testing.assert_array_equal(rec_lo.eta_dot[:, 0], rec_hi.eta_dot[:, 0])
    np.testing.assert_array_equal(rec_lo.eta[:, :, 0], rec_hi.eta[:, :, 0])
    np.testing.assert_array_equal(rec_lo.eta[:E2], rec_hi.eta[:E2])  # ideal block: no estimator, no change
    assert not np.array_equal(rec_lo.received, rec_hi.received)


def test_gilbert_elliott_realised_rate_and_mean_burst_from_config():
    p, burst, E = 0.2, 3.0, 300
    lost = lost_packets(config(kind=ChannelKind.gilbert_elliott, loss_rate=p, mean_burst=burst), E)
    rho = 1 - 1 / burst - p / (burst * (1 - p))  # lag-1 correlation of the two-state chain
    sd = np.sqrt(p * (1 - p) / lost.size * (1 + rho) / (1 - rho))
    assert abs(lost.mean() - p) < 5 * sd
    runs = burst_lengths(lost)
    sd_run = np.sqrt(1 - 1 / burst) * burst / np.sqrt(runs.size)  # geometric with mean ``burst``
    assert abs(runs.mean() - burst) < 5 * sd_run
    bernoulli = burst_lengths(lost_packets(config(loss_rate=p), E))
    assert bernoulli.mean() < 1.0 / (1 - p) + 0.05 < runs.mean()  # i.i.d. bursts are short: 1 / (1 - p)


@pytest.mark.parametrize(
    ("kind", "rate", "expect_received"),
    [(ChannelKind.none, 0.5, True), (ChannelKind.bernoulli, 0.0, True), (ChannelKind.bernoulli, 1.0, False),
     (ChannelKind.gilbert_elliott, 0.0, True)],
)
def test_channel_kinds_at_the_extremes(kind, rate, expect_received):
    cfg = config(200.0, kind=kind, loss_rate=rate)
    broadcast, received, noise = evaluate.draw_channel(cfg, 4, 2)
    assert broadcast.sum() == 50 and noise is None  # t = 0, 4, ..., 196 s
    assert (received[:, broadcast] == expect_received).all()
    assert not received[:, ~broadcast].any()


def test_positioning_noise_draw_is_common_to_the_followers_and_has_the_configured_std():
    E = 200
    sigma = expand_groups(NOISE)
    broadcast, _, noise = evaluate.draw_channel(config(noise=NOISE), E, 2)
    assert noise.shape == (E, broadcast.sum(), 1, 10)  # one packet per broadcast, the same for both followers
    flat = noise.reshape(-1, 10)
    np.testing.assert_allclose(flat.std(axis=0), sigma, rtol=0.02)
    assert (np.abs(flat.mean(axis=0)) < 4 * sigma / np.sqrt(flat.shape[0])).all()
    _, _, same = evaluate.draw_channel(config(kind=ChannelKind.gilbert_elliott, loss_rate=0.3, noise=NOISE), E, 2)
    np.testing.assert_array_equal(same, noise)  # nor does the channel model change it


def test_unreachable_gilbert_elliott_rate_is_a_user_error():
    cfg = replace(config(), channel=replace(ChannelConfig(), kind=ChannelKind.gilbert_elliott, loss_rate=0.8,
                                            mean_burst=2.0))  # bypasses validate(): draw_channel must still say
    with pytest.raises(UserError, match="channel"):
        evaluate.draw_channel(cfg, 2, 2)

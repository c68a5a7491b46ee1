"""Broadcast schedule and loss masks (DESIGN §4, MATH §5, A12)."""

from __future__ import annotations

import numpy as np
import pytest

from uuvgrukf.kernels import channel


def test_broadcast_schedule_of_the_paper_scenario():
    b = channel.broadcast_steps(15000, 0.1, 4.0)  # 1500 s at dt = 0.1 s
    assert b.shape == (15000,) and b.dtype == bool
    assert b.sum() == 375
    assert b[0] and b[40] and not b[39] and not b[41]
    assert np.array_equal(np.flatnonzero(b), np.arange(0, 15000, 40))


@pytest.mark.parametrize(
    ("dt", "period", "every"),
    [
        (0.1, 0.3, 3),  # period / dt = 2.9999999999999996: int() or floor would give 2
        (0.1, 0.7, 7),  # 6.999999999999999
        (0.2, 0.6, 3),  # 2.9999999999999996
        (0.1, 2.3, 23),  # 22.999999999999996
        (0.01, 0.07, 7),  # 7.000000000000001: ceil would give 8
        (0.1, 0.1, 1),  # every step
    ],
)
def test_broadcast_period_tolerates_float_round_off(dt, period, every):
    steps = channel.broadcast_steps(100, dt, period)
    np.testing.assert_array_equal(np.flatnonzero(steps), np.arange(0, 100, every))


@pytest.mark.parametrize("period", [4.05, 0.05, 0.0, -4.0, 4.0 + 1e-6])
def test_broadcast_period_not_a_positive_multiple_of_dt_raises(period):
    with pytest.raises(ValueError, match="broadcast period"):
        channel.broadcast_steps(100, 0.1, period)


def test_bernoulli_realised_loss_within_binomial_bounds():
    p, shape = 0.1, (200, 375, 2)
    lost = channel.bernoulli_lost(np.random.default_rng(7), shape, p)
    assert lost.shape == shape and lost.dtype == bool
    n = lost.size
    assert abs(lost.mean() - p) < 5 * np.sqrt(p * (1 - p) / n)
    # independent along packets: P(lost | previous lost) is still p
    prev = lost[:, :-1]
    assert abs(lost[:, 1:][prev].mean() - p) < 5 * np.sqrt(p * (1 - p) / prev.sum())


def test_bernoulli_common_random_numbers_give_nested_losses():
    lo = channel.bernoulli_lost(np.random.default_rng(11), (50, 375, 2), 0.05)
    hi = channel.bernoulli_lost(np.random.default_rng(11), (50, 375, 2), 0.2)
    assert np.all(hi[lo])  # every packet lost at 5 % is also lost at 20 %
    assert lo.sum() < hi.sum()
    assert not channel.bernoulli_lost(np.random.default_rng(11), 100, 0.0).any()
    assert channel.bernoulli_lost(np.random.default_rng(11), 100, 1.0).all()


@pytest.mark.parametrize(
    "draw",
    [
        lambda rng, p: channel.bernoulli_lost(rng, (3, 20, 2), p),
        lambda rng, p: channel.gilbert_elliott_lost(rng, (3, 20, 2), p, 3.0),
    ],
)
def test_draw_count_does_not_depend_on_loss_rate(draw):
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    draw(rng_a, 0.0)
    draw(rng_b, 0.3)
    assert rng_a.random() == rng_b.random()


def _burst_lengths(lost: np.ndarray) -> np.ndarray:
    """Lengths of runs of consecutive losses along axis 1. Shapes: ``(B, M, L) -> (n_runs,)``."""
    seq = np.moveaxis(lost, 1, -1).reshape(-1, lost.shape[1]).astype(np.int8)
    padded = np.pad(seq, ((0, 0), (1, 1)))
    d = np.diff(padded, axis=1)
    starts, ends = np.nonzero(d == 1), np.nonzero(d == -1)
    return ends[1] - starts[1]


def test_gilbert_elliott_stationary_rate_and_mean_burst():
    p, burst, shape = 0.1, 3.0, (400, 375, 2)
    lost = channel.gilbert_elliott_lost(np.random.default_rng(3), shape, p, burst)
    assert lost.shape == shape and lost.dtype == bool
    # correlated chain: variance of the mean inflated by (1 + rho) / (1 - rho), rho = 1 - p_bg - p_gb
    rho = 1 - 1 / burst - p / (burst * (1 - p))
    sd = np.sqrt(p * (1 - p) / lost.size * (1 + rho) / (1 - rho))
    assert abs(lost.mean() - p) < 5 * sd
    first = lost[:, 0]  # initial state drawn from the stationary distribution
    assert abs(first.mean() - p) < 5 * np.sqrt(p * (1 - p) / first.size)
    runs = _burst_lengths(lost)
    sd_run = np.sqrt(1 - 1 / burst) * burst / np.sqrt(runs.size)  # geometric, mean = burst
    assert abs(runs.mean() - burst) < 5 * sd_run + 0.02  # 0.02: runs cut at the episode ends
    # bursty, not i.i.d.: P(lost | previous lost) = 1 - 1 / burst
    prev = lost[:, :-1]
    assert abs(lost[:, 1:][prev].mean() - (1 - 1 / burst)) < 0.02


@pytest.mark.parametrize(
    ("loss_rate", "mean_burst"),
    [(0.1, 0.5), (1.5, 3.0), (-0.1, 3.0), (0.6, 1.0), (0.9, 2.0)],
)
def test_gilbert_elliott_infeasible_parameters_raise(loss_rate, mean_burst):
    with pytest.raises(ValueError):
        channel.gilbert_elliott_lost(np.random.default_rng(0), (2, 10, 2), loss_rate, mean_burst)


def test_gilbert_elliott_edge_cases_and_shape_check():
    assert not channel.gilbert_elliott_lost(np.random.default_rng(0), (2, 50, 2), 0.0, 4.0).any()
    channel.gilbert_elliott_lost(np.random.default_rng(0), (2, 50, 2), 0.5, 1.0)  # boundary: P(g->b) = 1
    with pytest.raises(ValueError, match="shape"):
        channel.gilbert_elliott_lost(np.random.default_rng(0), (2, 50), 0.1, 3.0)
    with pytest.raises(ValueError, match="loss rate"):
        channel.bernoulli_lost(np.random.default_rng(0), 10, 1.5)


def test_received_mask_only_at_broadcasts_and_consistent_with_lost():
    broadcast = channel.broadcast_steps(100, 0.1, 1.0)
    lost = channel.bernoulli_lost(np.random.default_rng(4), (3, int(broadcast.sum()), 2), 0.3)
    received = channel.received_mask(broadcast, lost)
    assert received.shape == (3, 100, 2) and received.dtype == bool
    assert not received[:, ~broadcast].any()
    assert np.array_equal(received[:, broadcast], ~lost)
    np.testing.assert_allclose(channel.realised_loss_rate(broadcast, received), lost.mean(axis=1), atol=1e-15)
    with pytest.raises(ValueError, match="broadcasts"):
        channel.received_mask(broadcast, lost[:, :-1])

"""The coasting rule (kalman.max_coast_s): a long outage cannot make a model-based estimate worse than holding
the last packet by more than the distance the estimate travels while it coasts."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.config import ChannelConfig, ChannelKind, Config, EvaluateConfig, KalmanConfig, validate
from uuvgrukf.stages import evaluate
from uuvgrukf.state import expand_groups

NAMES = ["hold", "kf", "gru", "gru_kf"]


class ExtrapolatingPredictor:
    """Test-only LeaderPredictor: constant-velocity extrapolation of the last sample by one 4-s period."""

    history_length = 3
    r_gru = expand_groups(KalmanConfig().r_gru_floor)

    def predict(self, histories: np.ndarray) -> np.ndarray:
        out = histories[:, -1].copy()
        out[:, :5] += 4.0 * out[:, 5:]
        return out


def outage_config(kind: ChannelKind, max_coast_s: float | None, duration: float = 600.0) -> Config:
    cfg = short_config(duration, channel=ChannelConfig(kind=kind, loss_rate=1.0),
                       evaluate=replace(EvaluateConfig(), episodes=1, estimators=NAMES, progress=False))
    cfg = replace(cfg, kalman=replace(cfg.kalman, max_coast_s=max_coast_s))
    validate(cfg)
    return cfg


def estimate_errors(cfg: Config) -> dict[str, float]:
    """Max over time and followers of the leader-estimate position error, per estimator."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(evaluate, "load_predictor_for", lambda _cfg: ExtrapolatingPredictor())
        rec, names, n = evaluate.simulate(cfg, show_progress=False)
    err = np.linalg.norm(rec.hat[..., :3] - rec.eta[:, :, :1, :3], axis=-1)  # (B, T, F)
    return {name: float(err[i * n:(i + 1) * n].max()) for i, name in enumerate(names)}


@pytest.mark.parametrize("kind", [ChannelKind.bernoulli, ChannelKind.gilbert_elliott])
def test_total_loss_from_the_start_is_bounded_by_hold_plus_the_coast(kind):
    cfg = outage_config(kind, max_coast_s=60.0)
    s = cfg.scenario
    speed = math.hypot(s.radius * s.yaw_rate, s.dive_rate)
    margin = 1.1 * speed * cfg.kalman.max_coast_s  # the estimate moves at most this far before it holds
    errors = estimate_errors(cfg)
    for name in ("kf", "gru", "gru_kf"):
        assert errors[name] <= errors["hold"] + margin, (name, errors)


def test_without_the_rule_the_kf_dead_reckons_far_beyond_hold():
    """The case the rule exists for: the t = 0 state has yaw rate 0, so the KF flies a straight line."""
    errors = estimate_errors(outage_config(ChannelKind.bernoulli, max_coast_s=None))
    assert errors["kf"] > 3 * errors["hold"], errors


def test_the_rule_is_silent_while_packets_arrive():
    """With every packet received nothing ever coasts: the rule changes no number."""
    on = outage_config(ChannelKind.none, max_coast_s=4.0, duration=120.0)
    on = replace(on, channel=ChannelConfig(kind=ChannelKind.none, loss_rate=0.0))
    off = replace(on, kalman=replace(on.kalman, max_coast_s=None))
    assert estimate_errors(on) == estimate_errors(off)

"""What an evaluate run records about the GRU it used and the leader it flew: the leader plans' ranges against
the GRU's training ranges and noise (the out-of-distribution lines), and a replayed track's record."""

from __future__ import annotations

import logging

import numpy as np

from uuvgrukf.config import Config, LeaderMode
from uuvgrukf.predictor.coverage import out_of_distribution
from uuvgrukf.predictor.noise import noise_coverage
from uuvgrukf.sim.params import build_params, drawn_episodes, nominal_episodes

log = logging.getLogger("uuvgrukf.stages.evaluate")


def plan_ranges(cfg: Config) -> dict[str, list[float]]:
    """The ranges of the leader plans this evaluate flies (every episode; drawn or nominal), over every step:
    what the GRU's training ranges are compared with (:mod:`uuvgrukf.predictor.coverage`)."""
    from uuvgrukf.predictor.coverage import training_ranges

    n = cfg.evaluate.episodes
    leaders = drawn_episodes(cfg, range(n)) if cfg.evaluate.leader is LeaderMode.drawn else nominal_episodes(cfg, n)
    plan = build_params(cfg, leaders, with_followers=False).plan
    return training_ranges(np.concatenate([plan.eta, plan.eta_dot], -1).reshape(-1, 10))


def training_coverage(cfg: Config, predictor) -> list[str]:
    """Where the scenario lies outside the GRU's training ranges, one line each (logged as warnings)."""
    if predictor is None or not hasattr(predictor, "ranges"):  # no GRU, or a test double without a card
        return []
    lines = out_of_distribution(predictor.ranges, cfg, predictor.features, plan_ranges(cfg))
    lines += noise_coverage(cfg.channel.noise, getattr(predictor, "input_noise", None))
    for line in lines:
        log.warning("warning: out of distribution: %s", line)
    return lines


def replay_record(cfg: Config) -> dict | None:
    """scenario=replay: the file, its hash, settings and every repair (scipy imported only for a replay)."""
    if cfg.scenario.kind.value != "replay":
        return None
    from uuvgrukf.sim.replay import replay_summary

    return replay_summary(cfg)

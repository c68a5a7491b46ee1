"""What an evaluate run records about the GRU it used and the leader it flew: the leader plans' ranges against
the GRU's training ranges and noise (the out-of-distribution lines), the current the leader flies through against
the one the GRU's dataset was generated in, and a replayed track's record."""

from __future__ import annotations

import json
import logging

import numpy as np
import yaml

from uuvgrukf.config import Config, LeaderMode
from uuvgrukf.config.groups import CURRENT_COMPONENTS
from uuvgrukf.kernels.current import at_vehicles, felt_ranges
from uuvgrukf.predictor.card import card_path
from uuvgrukf.predictor.coverage import REL_MARGIN, out_of_distribution
from uuvgrukf.predictor.noise import noise_coverage
from uuvgrukf.sim.params import SimParams, build_params, drawn_episodes, nominal_episodes

log = logging.getLogger("uuvgrukf.stages.evaluate")

# the per-episode columns of the current a leader felt (generate's episode table; kernels.current.felt_ranges)
FELT_COLUMNS = tuple(f"current_{k}" for k in ("speed_min", "speed_max", "down_min", "down_max",
                                               "direction_swing_deg"))
FELT = {  # summary / card key -> (the felt_ranges keys it reduces, unit, what it is)
    "speed_mps": (("speed_min", "speed_max"), "m/s", "current speed at the leader"),
    "down_mps": (("down_min", "down_max"), "m/s", "vertical current (down) at the leader"),
    "direction_swing_deg": (("direction_swing_deg",), "deg", "swing of the current's direction within an episode"),
}
# the scale a quantity's REL_MARGIN is taken of besides its own range: the down component is a part of the speed
# (a few mm/s of vertical current the dataset did not happen to meet are inside it), a swing is an angle
MARGIN_SCALE = {"speed_mps": lambda speed: 0.0, "down_mps": lambda speed: speed, "direction_swing_deg": lambda _: 360.0}


def leader_params(cfg: Config, episodes: range | None = None) -> SimParams:
    """The leader-only params of the ``episodes`` (default: every one) this evaluate flies, drawn or nominal."""
    episodes = range(cfg.evaluate.episodes) if episodes is None else episodes
    leaders = (drawn_episodes(cfg, episodes) if cfg.evaluate.leader is LeaderMode.drawn
               else nominal_episodes(cfg, len(episodes)))
    return build_params(cfg, leaders, with_followers=False, episode_ids=episodes)


def plan_ranges(cfg: Config, params: SimParams | None = None) -> dict[str, list[float]]:
    """The ranges of the leader plans this evaluate flies (every episode; drawn or nominal), over every step:
    what the GRU's training ranges are compared with (:mod:`uuvgrukf.predictor.coverage`)."""
    from uuvgrukf.predictor.coverage import training_ranges

    plan = (params or leader_params(cfg)).plan
    return training_ranges(np.concatenate([plan.eta, plan.eta_dot], -1).reshape(-1, 10))


def reduce_felt(felt: dict[str, np.ndarray]) -> dict[str, list[float] | float]:
    """Per-episode :func:`~uuvgrukf.kernels.current.felt_ranges` over a set of episodes: the speed's and the down
    component's [lowest, highest], the largest direction swing."""
    out: dict[str, list[float] | float] = {}
    for key, (names, _, _) in FELT.items():
        if len(names) == 2:
            out[key] = [float(np.min(felt[names[0]])), float(np.max(felt[names[1]]))]
        else:
            out[key] = float(np.max(felt[names[0]]))
    return out


def leader_felt(params: SimParams) -> dict[str, np.ndarray]:
    """Per batch row, what the leader feels of the current on its plan (the plan's depth: the profile), or zeros
    without a current."""
    p = params.plant.current if params.plant.hydro is None else params.plant.hydro.current
    if p is None:
        return felt_ranges(np.zeros((params.batch, params.n_steps, 3)), None)
    z = params.plan.eta[params.plan_rows, :, 2][..., None]  # (B, T, 1)
    v = at_vehicles(p, np.arange(params.batch), z, params.dt)[:, :, 0]
    return felt_ranges(v, None if p.components is None else p.components[p.rows])


def current_model(current: dict) -> str:
    """The current model of a config's ``current`` group (a plain dict): none, paper or gauss_markov."""
    if not current.get("enabled", True):
        return "none"
    return "gauss_markov" if any(isinstance(current.get(c), dict) for c in CURRENT_COMPONENTS) else "paper"


def current_summary(cfg: Config) -> dict:
    """summary.json's ``"current"``: the model, the depth profile, and what the leader feels of it over every
    episode's plan (``at_leader``: :data:`FELT`), worked out in ``evaluate.chunk_episodes`` at a time."""
    from uuvgrukf.config import to_dict

    n = cfg.evaluate.episodes
    chunk = cfg.evaluate.chunk_episodes or n
    parts = [leader_felt(leader_params(cfg, range(a, min(a + chunk, n)))) for a in range(0, n, chunk)]
    at = reduce_felt({k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
    return {"model": current_model(to_dict(cfg.current)), "profile": cfg.current.profile, "at_leader": at}


def current_card(ds, episode_ids: list[int]) -> dict:
    """The model card's ``"current"``: the model the dataset was generated with (its config's ``current`` group and
    ``generate.current_speed``) and what the leader felt of it over the fitted episodes (``at_leader``; null for a
    dataset generated before it was recorded)."""
    config = yaml.safe_load(ds.meta.get("config") or "") or {}
    current = config.get("current") or {}
    table = ds.episodes[ds.episodes["episode"].isin(episode_ids)]
    at = None
    if all(c in table for c in FELT_COLUMNS) and len(table):
        at = reduce_felt({c.removeprefix("current_"): table[c].to_numpy(float) for c in FELT_COLUMNS})
    return {"model": current_model(current), "config": current,
            "generate_current_speed": (config.get("generate") or {}).get("current_speed"), "at_leader": at}


def current_coverage(trained: dict | None, current: dict) -> list[str]:
    """One line per quantity of the current at the leader outside what the GRU's dataset had (``trained``: the
    card's ``"current"``; ``current``: :func:`current_summary`). A card without the record (trained before it
    was kept, on the paper's current) says nothing about the paper's current and one line otherwise."""
    if not trained or trained.get("at_leader") is None:
        if current["model"] in ("paper", "none") and current.get("profile") is None:
            return []
        what = current["model"] + (" with a depth profile" if current.get("profile") is not None else "")
        return [f"the model card records no training current (trained before currents were recorded); this run's "
                f"current is {what}: retrain on such a dataset to have it checked"]
    out = []
    for key, (_, unit, what) in FELT.items():
        got, had = current["at_leader"][key], trained["at_leader"][key]
        lo_s, hi_s = got if isinstance(got, list) else (0.0, got)
        lo, hi = had if isinstance(had, list) else (0.0, had)
        scale = MARGIN_SCALE[key](trained["at_leader"]["speed_mps"][1])
        margin = REL_MARGIN * max(hi - lo, abs(hi), abs(lo), scale, 1e-12)
        if lo_s < lo - margin or hi_s > hi + margin:
            shown = f"[{lo_s:.4g}, {hi_s:.4g}]" if isinstance(got, list) else f"{hi_s:.4g}"
            out.append(f"{what} = {shown} {unit} is outside the GRU's training range [{lo:.4g}, {hi:.4g}] {unit} "
                       f"(trained on current model {trained.get('model')})")
    return out


def _card(cfg: Config) -> dict | None:
    try:
        return json.loads(card_path(cfg.paths.model).read_text())
    except (OSError, ValueError):
        return None


def training_coverage(cfg: Config, predictor, current: dict | None = None) -> list[str]:
    """Where the scenario lies outside the GRU's training ranges, one line each (logged as warnings): the plans,
    the packet noise, and the current at the leader (``current``: :func:`current_summary`, computed if not given)."""
    if predictor is None or not hasattr(predictor, "ranges"):  # no GRU, or a test double without a card
        return []
    lines = out_of_distribution(predictor.ranges, cfg, predictor.features, plan_ranges(cfg))
    lines += noise_coverage(cfg.channel.noise, getattr(predictor, "input_noise", None))
    lines += current_coverage((_card(cfg) or {}).get("current"), current or current_summary(cfg))
    for line in lines:
        log.warning("warning: out of distribution: %s", line)
    return lines


def replay_record(cfg: Config) -> dict | None:
    """scenario=replay: the file, its hash, settings and every repair (scipy imported only for a replay)."""
    if cfg.scenario.kind.value != "replay":
        return None
    from uuvgrukf.sim.replay import replay_summary

    return replay_summary(cfg)

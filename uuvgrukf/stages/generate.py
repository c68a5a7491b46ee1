"""``uuvgrukf generate``: leader episodes (the paper's spiral dives and the manoeuvre families) to Parquet (DESIGN §7).

With ``generate.tracks`` (a glob of recorded tracks) the family ``replay`` cuts windows of ``scenario.duration_s``
from them (:func:`uuvgrukf.sim.replay.drawn_window`); the dataset's metadata ``"tracks"`` records each file's path,
SHA-256 and cleaning, and its episode table the file and window start (``track``, ``track_start_s``).

Episode 0 is the configured scenario (by default the paper's, MATH §7) and is always in the ``test`` split, so
that evaluating on the paper scenario is out of sample for the default GRU; the paper preset trains on it
explicitly. The other episodes draw radius, yaw rate, dive rate, start pose, current and uncertainty phase from
``generate.*`` ranges and are split train/val/test by ``generate.splits``. Under a Gauss-Markov current
(``current=gauss_markov``) the drawn speed and direction are the means of the episode's processes, and each
episode flies its own realisation of them (:func:`uuvgrukf.sim.params.current_processes`); the episode table records
what each leader felt of its current (``current_speed_min`` ... ``current_direction_swing_deg``), which the model
card keeps as the GRU's training current.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np
import pandas as pd
import yaml

from uuvgrukf import dataset
from uuvgrukf.config import Config, to_dict
from uuvgrukf.config.groups import GaussMarkovConfig
from uuvgrukf.config.rules import require
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import Ideal
from uuvgrukf.io import ensure_writable
from uuvgrukf.kernels.current import felt_ranges
from uuvgrukf.kernels.kinematics import ned_to_body
from uuvgrukf.progress import progress
from uuvgrukf.runtime import available_memory_bytes
from uuvgrukf.sim.params import EPISODE_FIELDS, Episodes, build_params, initial_state, nominal_episodes, with_plans
from uuvgrukf.sim.rollout import RolloutInputs, record_bytes, rollout
from uuvgrukf.sim.scenarios import drawn_plan
from uuvgrukf.state import ETA, ETA_DOT, NU
from uuvgrukf.streams import Streams

log = logging.getLogger("uuvgrukf")


def family_of_episodes(cfg: Config) -> list[str]:
    """Episode 0 is the scenario's own (``paper`` for the spiral); the others share ``generate.families`` out
    in turn."""
    fams, kind = cfg.generate.families, cfg.scenario.kind.value
    return ["paper" if kind == "spiral" else kind] + [fams[i % len(fams)] for i in range(cfg.generate.episodes - 1)]


def draw_episodes(cfg: Config) -> Episodes:
    """Episode 0 from the scenario config, the rest drawn: spirals (``paper``) from ``generate.*`` ranges as
    always (one ``generate`` stream, so a paper-only dataset is what it was), the other families from the
    ranges in ``scenario.<family>`` with one ``families`` stream per episode. Current and uncertainty phase
    come from ``generate.*`` for every family."""
    g, n = cfg.generate, cfg.generate.episodes
    rng = Streams(cfg.seed).rng("generate")
    m = n - 1

    def uniform(r: list[float]) -> np.ndarray:
        return rng.uniform(r[0], r[1], size=m)

    yaw = uniform(g.yaw_rate)
    sign = np.where(rng.random(m) < 0.5, -1.0, 1.0) if g.both_directions else np.ones(m)
    drawn = {
        "radius": uniform(g.radius), "yaw_rate": sign * yaw, "dive_rate": uniform(g.dive_rate),
        "x0": uniform(g.start_xy), "y0": uniform(g.start_xy), "z0": uniform(g.start_depth),
        "psi0": rng.uniform(-math.pi, math.pi, size=m),
        "current_speed": uniform(g.current_speed) if cfg.current.enabled else np.zeros(m),
        "current_direction": rng.uniform(0.0, 2.0 * math.pi, size=m),
        "plant_phase": uniform(g.plant_phase),
    }
    first = nominal_episodes(cfg, 1)
    episodes = Episodes(**{f: np.concatenate([getattr(first, f), drawn[f]]) for f in EPISODE_FIELDS})
    families = family_of_episodes(cfg)
    if families == ["paper"] * n:
        return replace(episodes, families=tuple(families))
    streams = Streams(cfg.seed)
    plans = episodes.plan_list()
    plans[0] = first.plan_list()[0]
    for e in range(1, n):
        if families[e] != "paper":
            plans[e] = drawn_plan(families[e], cfg, streams.episode_rng("families", e))
    return with_plans(episodes, plans, families)


def assign_splits(n: int, fractions: list[float], seed: int, families: list[str] | None = None) -> list[str]:
    """Episode 0 -> test; the others shuffled and cut by ``fractions`` within each family (stratified; at
    least one train and one val in a family of two or more)."""
    splits = ["test"] * n
    families = families or ["paper"] * n
    rng = np.random.default_rng(seed)
    for fam in dict.fromkeys(families[1:]):
        members = np.array([e for e in range(1, n) if families[e] == fam])
        others = rng.permutation(members)
        m = others.size
        f = np.asarray(fractions, float) / sum(fractions)
        n_train = max(1, round(f[0] * m)) if f[0] > 0 else 0
        n_val = max(1, round(f[1] * m)) if f[1] > 0 and m >= 2 else 0
        n_train = min(n_train, m - n_val)
        for i, ep in enumerate(others):
            splits[int(ep)] = "train" if i < n_train else "val" if i < n_train + n_val else "test"
    return splits


def recorded_tracks(episodes: Episodes) -> list[dict]:
    """The recorded tracks (``generate.tracks``, a replay scenario's file) the episodes fly windows of, once each
    in order of first use, with their hashes and cleaning (the dataset's metadata ``"tracks"``)."""
    seen: dict[str, dict] = {}
    for p in episodes.plans or ():
        fit = getattr(p, "fit", None)
        if fit is not None and fit.key not in seen:
            seen[fit.key] = fit.track.record()
    return list(seen.values())


# bytes of one dataset row: episode (int32), split and family (object pointers), t and the 15 state columns
ROW_BYTES = 4 + 8 + 8 + 8 + (len(ETA) + len(ETA_DOT) + len(NU)) * 8


def memory_needed(cfg: Config) -> int:
    """Bytes generate allocates at its peak: the leader's record of every episode (one batched rollout), the body
    velocities, a Gauss-Markov current's processes and table, and the dataset's rows held four times (the column
    arrays, the DataFrame, the Arrow table and Parquet's buffers). Measured: 950 bytes per episode and step (peak
    RSS, 1000 x 3000 steps, the paper's current); this gives 1097."""
    B, T = cfg.generate.episodes, cfg.scenario.n_steps
    return record_bytes(B, T, 1) + B * T * (len(NU) * 8 + 4 * ROW_BYTES + 2 * 3 * 8)


def check_memory(cfg: Config, available: int | None) -> None:
    """Refuse, before allocating, a dataset that cannot fit in the available memory."""
    need = memory_needed(cfg)
    if available is None or need <= available:
        return
    gib = 2.0**30
    raise UserError(
        f"generate needs about {need / gib:.3g} GiB ({cfg.generate.episodes} episodes x {cfg.scenario.n_steps} "
        f"steps in one rollout) but {available / gib:.3g} GiB is available: lower generate.episodes or shorten "
        f"scenario.duration_s"
    )


def check_current(cfg: Config) -> None:
    """A Gauss-Markov speed's mean is drawn per episode from ``generate.current_speed``: that range must lie within
    the process's bounds."""
    v, (lo, hi) = cfg.current.speed, cfg.generate.current_speed
    if cfg.current.enabled and isinstance(v, GaussMarkovConfig):
        require(v.min <= lo and hi <= v.max,
                f"generate.current_speed ({cfg.generate.current_speed}) draws each episode's mean speed, which must "
                f"lie within [current.speed.min, current.speed.max] = [{v.min}, {v.max}]")


def felt_columns(params, rec) -> dict[str, np.ndarray]:
    """The episode table's record of the current each leader felt at its own depth (``current_speed_min`` ...
    ``current_direction_swing_deg``, :func:`uuvgrukf.kernels.current.felt_ranges`): the model card's training
    current (:func:`uuvgrukf.stages.coverage.current_card`)."""
    p = params.plant.current if params.plant.hydro is None else params.plant.hydro.current
    comps = None if p is None or p.components is None else p.components[p.rows]
    felt = felt_ranges(rec.current[:, :, 0], comps)
    return {f"current_{k}": v for k, v in felt.items()}


def run_generate(cfg: Config) -> dict:
    """Simulate every leader episode in one batched rollout and write ``paths.dataset``."""
    start = time.perf_counter()
    check_current(cfg)
    check_memory(cfg, available_memory_bytes())
    ensure_writable(cfg.paths.dataset)
    episodes = draw_episodes(cfg)  # recorded tracks are read and cleaned here, before the rollout
    if cfg.generate.tracks:
        n = sum(f == "replay" for f in (episodes.families or ()))
        log.info("generate: %d windows of %g s from %d recorded tracks (%s)", n, cfg.scenario.duration_s,
                 len(recorded_tracks(episodes)), cfg.generate.tracks)
    params = build_params(cfg, episodes, with_followers=False)
    eta0, eta_dot0 = initial_state(cfg, params)
    B, T = params.batch, params.n_steps
    inputs = RolloutInputs(broadcast=np.zeros(T, bool), received=np.zeros((B, T, 0), bool))
    log.info("generate: %d leader episodes x %d steps (dt = %g s)", B, T, params.dt)
    with progress("generate", T) as update:
        rec = rollout(params, Ideal(), eta0, eta_dot0, inputs, progress=update, backend=cfg.sim.backend.value,
                      row_names=[f"episode {b}" for b in range(B)])

    families = list(episodes.families or ["paper"] * B)
    splits = assign_splits(B, cfg.generate.splits, cfg.seed, families)
    eta, eta_dot = rec.eta[:, :, 0], rec.eta_dot[:, :, 0]  # (B, T, 5)
    nu = ned_to_body(eta, eta_dot)
    cols = {
        "episode": np.repeat(np.arange(B, dtype=np.int32), T),
        "split": np.repeat(np.array(splits, dtype=object), T),
        "family": np.repeat(np.array(families, dtype=object), T),
        "t": np.tile(rec.t, B),
    }
    for j, name in enumerate(ETA):
        cols[name] = eta[..., j].ravel()
        cols[ETA_DOT[j]] = eta_dot[..., j].ravel()
    for j, name in enumerate(NU):
        cols[name] = nu[..., j].ravel()
    frame = pd.DataFrame(cols)
    table = pd.DataFrame({"episode": np.arange(B, dtype=np.int32), "split": splits, **episodes.as_columns(),
                          **felt_columns(params, rec)})
    config_yaml = yaml.safe_dump(to_dict(cfg), sort_keys=False)
    path = dataset.write_dataset(cfg.paths.dataset, frame, table, config_yaml, recorded_tracks(episodes))
    counts = {s: splits.count(s) for s in dataset.SPLITS}
    wall = time.perf_counter() - start
    log.info("generate: wrote %s (%d rows; splits %s) in %.1f s", path, len(frame), counts, wall)
    return {"path": str(path), "episodes": B, "steps": T, "splits": counts, "wall_s": wall}

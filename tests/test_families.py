"""Leader families across the pipeline (issue 10): evaluate.leader=drawn (a plan per episode, the same in every
estimator's rows, seeded, chunk-invariant, never generate's streams), generate.families (a family column, every
family present, splits stratified), a paper-only dataset exactly as before families existed, and an empty family
list refused."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from conftest import run_cli, short_config

from uuvgrukf import dataset
from uuvgrukf.config import FAMILIES, EvaluateConfig, GenerateConfig, LeaderMode, PathsConfig, ScenarioKind
from uuvgrukf.sim.params import EPISODE_FIELDS, drawn_episodes, nominal_episodes
from uuvgrukf.stages.evaluate import run_evaluate, simulate
from uuvgrukf.stages.generate import assign_splits, draw_episodes, run_generate
from uuvgrukf.streams import Streams

KINDS = [k.value for k in ScenarioKind if k is not ScenarioKind.replay]  # replay needs a file: test_replay.py


def drawn_config(kind: str, duration_s: float = 20.0, episodes: int = 3, seed: int = 0, **evaluate):
    cfg = short_config(duration_s)
    return replace(cfg, seed=seed, scenario=replace(cfg.scenario, kind=ScenarioKind(kind)),
                   evaluate=replace(EvaluateConfig(), estimators=["ideal", "hold", "kf"], episodes=episodes,
                                    leader=LeaderMode.drawn, progress=False, **evaluate))


def leader_plans(rec) -> np.ndarray:
    """The leader's plan in every row of a record, ``(B, T, 17)``: eta_d, eta_dot_d (which is the plan's) and
    the commanded rates."""
    return np.concatenate([rec.eta_d[:, :, 0], rec.eta_dot_d[:, :, 0], rec.yaw_cmd[..., None],
                           rec.dive_cmd[..., None]], -1)


# --------------------------------------------------------------------------------------------------------------
# evaluate.leader=drawn


@pytest.mark.parametrize("kind", KINDS)
def test_drawn_leader_differs_per_episode_and_is_shared_by_every_estimator(kind):
    cfg = drawn_config(kind)
    rec, names, n = simulate(cfg, show_progress=False)
    S = len(names)
    plans = leader_plans(rec).reshape(S, n, *rec.eta_d.shape[1:2], -1)  # row s * n + e: estimator s, episode e
    for s in range(1, S):  # the same plans (and so the same leader) in every estimator block
        np.testing.assert_array_equal(plans[s], plans[0])
        np.testing.assert_array_equal(rec.eta[s * n:(s + 1) * n, :, 0], rec.eta[:n, :, 0])
    for a in range(n):  # a plan of its own per episode, none the nominal one
        for b in range(a + 1, n):
            assert not np.allclose(plans[0, a], plans[0, b])
    nominal = leader_plans(simulate(replace(cfg, evaluate=replace(cfg.evaluate, leader=LeaderMode.nominal,
                                                                  episodes=1)), show_progress=False)[0])
    assert not any(np.allclose(plans[0, e], nominal[0]) for e in range(n))
    other = leader_plans(simulate(replace(cfg, seed=1), show_progress=False)[0])[:n]
    assert not any(np.allclose(plans[0, e], other[e]) for e in range(n))
    again = leader_plans(simulate(cfg, show_progress=False)[0])[:n]
    np.testing.assert_array_equal(again, plans[0])
    # a chunk of episodes (as evaluate.chunk_episodes runs them) draws what the batch draws
    chunk = leader_plans(simulate(cfg, show_progress=False, episodes=range(1, n))[0])
    np.testing.assert_array_equal(chunk.reshape(S, n - 1, *chunk.shape[1:]), plans[:, 1:])


@pytest.mark.parametrize("kind", KINDS)
def test_drawn_leader_uses_its_own_stream_not_generates(kind):
    """Evaluation is out of sample: the drawn plans come from ``evaluate-leader`` only and equal none of the
    plans generate draws for the same family and seed."""
    cfg = drawn_config(kind, duration_s=300.0, episodes=4)
    family = "paper" if kind == "spiral" else kind
    cfg = replace(cfg, generate=replace(GenerateConfig(), episodes=9, families=[family]))
    used = []
    rng, episode_rng = Streams.rng, Streams.episode_rng
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Streams, "rng", lambda self, name: used.append(name) or rng(self, name))
        mp.setattr(Streams, "episode_rng", lambda self, name, e: used.append(name) or episode_rng(self, name, e))
        drawn = drawn_episodes(cfg, range(4))
    assert set(used) == {"evaluate-leader"}
    generated = draw_episodes(cfg)
    starts = {(p.x0, p.y0, p.z0, p.psi0) for p in generated.plan_list()}
    assert not starts & {(p.x0, p.y0, p.z0, p.psi0) for p in drawn.plan_list()}
    assert drawn.families == (kind,) * 4


def test_chunked_drawn_run_flies_the_same_plans_as_one_batch(tmp_path):
    """evaluate.chunk_episodes: each episode draws from its own per-episode stream, so chunks of 2 (episodes 0-1,
    then 2) fly what one batch flies: the saved leader time series and every metric equal."""
    runs = {}
    for chunk in (None, 2):
        cfg = drawn_config("random", episodes=3, chunk_episodes=chunk, save_timeseries=3)
        run_evaluate(cfg, tmp_path / f"chunk{chunk}")
        runs[chunk] = (pd.read_parquet(tmp_path / f"chunk{chunk}" / "timeseries.parquet"),
                       pd.read_parquet(tmp_path / f"chunk{chunk}" / "metrics.parquet"))
    (series, metrics), (chunked, chunked_metrics) = runs[None], runs[2]
    cols = ["episode", "estimator", "t", "d_x", "d_y", "d_z", "d_theta", "d_psi", "yaw_cmd", "dive_cmd", "x", "y"]
    lead, chunked_lead = (s[s.vehicle == 0][cols].reset_index(drop=True) for s in (series, chunked))
    assert lead.episode.nunique() == 3 and lead.groupby("episode").d_psi.std().min() > 0
    pd.testing.assert_frame_equal(chunked_lead, lead)
    pd.testing.assert_frame_equal(chunked_metrics, metrics)


# --------------------------------------------------------------------------------------------------------------
# generate.families


def test_generate_mixes_every_family_with_a_family_column_and_stratified_splits(tmp_path):
    cfg = short_config(30.0)
    cfg = replace(cfg, generate=replace(GenerateConfig(), episodes=14, families=list(FAMILIES)),
                  paths=replace(PathsConfig(), dataset=str(tmp_path / "mixed.parquet")))
    run_generate(cfg)
    ds = dataset.read_dataset(tmp_path / "mixed.parquet")
    table, frame = ds.episodes, ds.frame
    assert set(table.family) == set(FAMILIES) and set(frame.family) == set(FAMILIES)
    per_episode = frame.groupby("episode").family.agg(["nunique", "first"])
    assert (per_episode["nunique"] == 1).all()
    np.testing.assert_array_equal(per_episode["first"].to_numpy(), table.sort_values("episode").family.to_numpy())
    assert table.loc[table.episode == 0, "split"].item() == "test"
    assert table.loc[table.episode == 0, "family"].item() == "paper"
    drawn = table[table.episode > 0]
    for fam, rows in drawn.groupby("family"):
        assert len(rows) >= 2
        assert {"train", "val"} <= set(rows.split), (fam, list(rows.split))
    # each family flies its own kind of plan: spirals keep their columns, the others fly at U and the survey
    # routes have turns (a 30-s yo-yo or random plan may not reach its first switch)
    spirals, others = table[table.family == "paper"], table[table.family != "paper"]
    assert spirals.radius.notna().all() and (spirals.switches == 0).all()
    assert others.radius.isna().all() and np.allclose(others.speed, cfg.scenario.speed)
    assert (others[others.family.isin(["lawnmower", "waypoints"])].switches > 0).all()


@pytest.mark.parametrize("seed", range(5))
def test_splits_are_stratified_by_family(seed):
    """Every family with m >= 2 drawn episodes gets round(0.7 m) (at least 1) train and round(0.15 m) (at least
    1) val episodes; episode 0 is always test; the same seed gives the same splits."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 60))
    families = ["paper"] + list(rng.choice(FAMILIES, size=n - 1, p=[0.4, 0.3, 0.15, 0.1, 0.05]))
    fractions = [0.7, 0.15, 0.15]
    splits = assign_splits(n, fractions, seed, families)
    assert splits == assign_splits(n, fractions, seed, families) and splits[0] == "test"
    for fam in set(families[1:]):
        got = [splits[e] for e in range(1, n) if families[e] == fam]
        m = len(got)
        if m >= 2:
            n_val = max(1, round(0.15 * m))
            n_train = min(max(1, round(0.7 * m)), m - n_val)
            assert (got.count("train"), got.count("val")) == (n_train, n_val), (fam, m, got)
        else:
            assert got == ["train"]


def old_draw_episodes(cfg) -> dict[str, np.ndarray]:
    """The episode table's values as ``draw_episodes`` drew them before families existed (commit 059e926)."""
    g, n = cfg.generate, cfg.generate.episodes
    rng = Streams(cfg.seed).rng("generate")
    m = n - 1

    def uniform(r):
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
    return {f: np.concatenate([getattr(first, f), drawn[f]]) for f in EPISODE_FIELDS}


def old_assign_splits(n: int, fractions: list[float], seed: int) -> list[str]:
    """``assign_splits`` before families existed (commit 059e926)."""
    splits = ["test"] * n
    others = np.random.default_rng(seed).permutation(np.arange(1, n))
    m = others.size
    if m == 0:
        return splits
    f = np.asarray(fractions, float) / sum(fractions)
    n_train = max(1, round(f[0] * m)) if f[0] > 0 else 0
    n_val = max(1, round(f[1] * m)) if f[1] > 0 and m >= 2 else 0
    n_train = min(n_train, m - n_val)
    for i, ep in enumerate(others):
        splits[int(ep)] = "train" if i < n_train else "val" if i < n_train + n_val else "test"
    return splits


@pytest.mark.parametrize(("seed", "episodes", "both_directions"), [(0, 64, True), (7, 17, True), (3, 9, False)])
def test_paper_only_families_reproduce_the_dataset_from_before_families(tmp_path, seed, episodes, both_directions):
    cfg = short_config(20.0)
    cfg = replace(cfg, seed=seed, generate=replace(GenerateConfig(), episodes=episodes, families=["paper"],
                                                   both_directions=both_directions),
                  paths=replace(PathsConfig(), dataset=str(tmp_path / "paper.parquet")))
    used = []
    rng, episode_rng = Streams.rng, Streams.episode_rng
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Streams, "rng", lambda self, name: used.append(name) or rng(self, name))
        mp.setattr(Streams, "episode_rng", lambda self, name, e: used.append(name) or episode_rng(self, name, e))
        eps = draw_episodes(cfg)
        run_generate(cfg)
    assert "families" not in used and set(used) <= {"generate"}, used
    want = old_draw_episodes(cfg)
    for f in EPISODE_FIELDS:
        np.testing.assert_array_equal(getattr(eps, f), want[f], err_msg=f)
    assert eps.plans is None and eps.families == ("paper",) * episodes  # the spirals the columns describe
    splits = old_assign_splits(episodes, cfg.generate.splits, seed)
    assert assign_splits(episodes, cfg.generate.splits, seed, list(eps.families)) == splits
    table = dataset.read_dataset(tmp_path / "paper.parquet").episodes.sort_values("episode")
    assert list(table.split) == splits and set(table.family) == {"paper"}
    for f in EPISODE_FIELDS:
        np.testing.assert_array_equal(table[f].to_numpy(float), want[f], err_msg=f)


def test_empty_family_list_is_one_error_line_naming_the_key(tmp_path):
    run = tmp_path / "run"
    proc = run_cli("generate", "debug=tiny", f"hydra.run.dir={run}", "generate.families=[]",
                   f"paths.dataset={tmp_path / 'd.parquet'}", cwd=tmp_path)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and "generate.families" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not run.exists() and not (tmp_path / "d.parquet").exists()

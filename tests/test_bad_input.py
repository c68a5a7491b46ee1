"""Bad input found by held-out scenarios: one ``error:`` line naming the key, exit 2, no run directory left."""

from __future__ import annotations

import pytest
from conftest import run_cli

from uuvgrukf.config import Config, EvaluateConfig
from uuvgrukf.errors import UserError
from uuvgrukf.stages.evaluate import check_memory, memory_needed


def assert_refused(tmp_path, stage: str, *overrides: str, names: tuple[str, ...]) -> str:
    run = tmp_path / "run"
    proc = run_cli(stage, "debug=tiny", f"hydra.run.dir={run}", f"paths.dataset={tmp_path / 'd.parquet'}",
                   f"paths.model={tmp_path / 'm.pt'}", *overrides, cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])
    assert not run.exists(), sorted(p.name for p in run.iterdir())
    return lines[0]


@pytest.mark.parametrize("stage", ["generate", "train", "evaluate"])
def test_negative_seed_names_seed(tmp_path, stage):
    assert_refused(tmp_path, stage, "seed=-1", names=("seed",))


def test_broadcast_period_off_the_grid_is_refused_by_the_config(tmp_path):
    assert_refused(tmp_path, "evaluate", "channel.broadcast_period_s=4.000001", names=("channel.broadcast_period_s",))


def test_a_run_that_cannot_fit_in_memory_is_refused_before_allocating(tmp_path):
    assert_refused(tmp_path, "evaluate", "scenario.duration_s=1e13", "metrics.t0_s=20",
                   names=("evaluate.chunk_episodes", "evaluate.save_timeseries"))


def test_memory_estimate_follows_the_saved_episodes():
    cfg = Config()
    full = memory_needed(cfg)  # one saved episode per estimator; every other row streams its metrics
    every = memory_needed(Config(evaluate=EvaluateConfig(save_timeseries=20)))
    no_series = memory_needed(Config(evaluate=EvaluateConfig(save_timeseries=0)))
    assert every > 8 * full and full > 2 * no_series > 0
    # 5 saved rows x 15000 steps x 3 vehicles: the record alone is 7.8e7 bytes, one written block 4.7e7 more
    assert 1.2e8 < full < 4e8
    # ten times the episodes, in chunks of the default size: no records for the ones not saved
    more = memory_needed(Config(evaluate=EvaluateConfig(episodes=200, chunk_episodes=20)))
    assert abs(more - full) < 0.1 * full
    check_memory(cfg, available=None)  # unknown: no refusal
    check_memory(cfg, available=full)
    with pytest.raises(UserError, match=r"evaluate\.chunk_episodes"):
        check_memory(cfg, available=full - 1)


@pytest.mark.parametrize("channel", ["bernoulli", "gilbert_elliott"])
def test_total_loss_runs_as_a_fault_test_in_both_channel_kinds(tmp_path, channel):
    run = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", f"channel={channel}", "channel.loss_rate=1.0",
                   "evaluate.estimators=[hold,kf]", f"hydra.run.dir={run}", "evaluate.progress=false", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (run / "summary.json").exists()

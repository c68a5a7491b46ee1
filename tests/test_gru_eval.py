"""evaluate with a real (tiny) GRU: chunked = unchunked, training coverage in summary.json, R_gru >= noise."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import background, run_cli

from uuvgrukf.state import expand_groups

NOISE = [0.5, 0.01, 0.05, 0.002]


PATHS = ["paths.dataset={cwd}/leader.parquet", "paths.model={cwd}/gru.pt"]
TINY_MODEL = background(__file__, *((stage, "debug=tiny", "generate.both_directions=false", *PATHS,
                                     f"hydra.run.dir={{cwd}}/{stage}") for stage in ("generate", "train")))


@pytest.fixture(scope="module")
def tiny_model():
    """A right-turn-only tiny dataset and model (so that a left turn is out of its range), made beside the tests
    (conftest.Background)."""
    root = TINY_MODEL.result()[0]
    return root, [p.replace("{cwd}", str(root)) for p in PATHS]


def evaluate(root, paths, name: str, *overrides: str) -> tuple[pd.DataFrame, dict]:
    run = root / name
    proc = run_cli("evaluate", "debug=tiny", *paths, f"hydra.run.dir={run}", "evaluate.progress=false",
                   *overrides, cwd=root)
    assert proc.returncode == 0, proc.stderr
    return pd.read_parquet(run / "metrics.parquet"), json.loads((run / "summary.json").read_text())


@pytest.mark.slow  # chunk invariance stays fast in test_backends.py and test_cli.py
def test_chunked_equals_one_batch_for_every_estimator_with_noise_and_bursts(tiny_model):
    root, paths = tiny_model
    common = ["evaluate.episodes=3", "channel=gilbert_elliott", "channel.loss_rate=0.4",
              f"channel.noise=[{','.join(map(str, NOISE))}]"]
    whole, _ = evaluate(root, paths, "whole", *common)
    chunked, _ = evaluate(root, paths, "chunked", *common, "evaluate.chunk_episodes=1")
    assert set(whole["estimator"]) == {"ideal", "hold", "kf", "gru", "gru_kf"}
    pd.testing.assert_frame_equal(chunked[whole.columns[:4]], whole[whole.columns[:4]])
    values = whole.columns[4:]
    np.testing.assert_allclose(chunked[values].to_numpy(float), whole[values].to_numpy(float),
                               rtol=0, atol=1e-9, equal_nan=True)


def test_in_range_scenario_has_no_out_of_distribution_entry(tiny_model):
    root, paths = tiny_model
    _, summary = evaluate(root, paths, "in_range", "evaluate.estimators=[kf,gru_kf]")
    assert summary["out_of_distribution"] == []
    assert summary["model_card"] == str(root / "gru.json")


def test_left_turn_on_a_right_turn_model_is_flagged(tiny_model):
    root, paths = tiny_model
    _, summary = evaluate(root, paths, "left", "scenario.yaw_rate=-0.03", "evaluate.estimators=[gru_kf]")
    (line,) = summary["out_of_distribution"]
    assert "yaw rate" in line and "-0.03" in line
    card = json.loads((root / "gru.json").read_text())
    assert card["training_ranges"]["yaw_rate"][1] > 0 >= card["training_ranges"]["yaw_rate"][0] - 1e-3


def test_no_gru_no_coverage_check(tiny_model):
    root, paths = tiny_model
    _, summary = evaluate(root, paths, "kf_only", "scenario.yaw_rate=-0.03", "evaluate.estimators=[kf]")
    assert summary["out_of_distribution"] == [] and summary["model_card"] is None


def test_r_gru_is_never_below_the_packet_noise(tiny_model):
    root, paths = tiny_model
    _, summary = evaluate(root, paths, "noisy", f"channel.noise=[{','.join(map(str, NOISE))}]",
                          "evaluate.estimators=[gru_kf]")
    floor = expand_groups([0.25, 1e-4, 2.5e-3, 4e-6]) + expand_groups(NOISE) ** 2
    np.testing.assert_allclose(summary["r_gru_floor"], floor)
    assert np.all(np.asarray(summary["r_gru"]) >= floor)


def test_the_coverage_check_compares_the_plans_evaluate_flies():
    """The scenario's ranges come from the plans it flies, so a GRU trained on heading-keeping yo-yo plans is in
    range on them (the spiral's parameters, which every kind used to be compared by, would flag a yaw rate) and
    out of range on the spiral."""
    from dataclasses import replace

    from conftest import short_config

    from uuvgrukf.config import EvaluateConfig, Features, LeaderMode, ScenarioKind, validate
    from uuvgrukf.predictor.coverage import out_of_distribution
    from uuvgrukf.stages.coverage import plan_ranges

    base = short_config(300.0, evaluate=replace(EvaluateConfig(), episodes=4, leader=LeaderMode.drawn))
    yoyo = replace(base, scenario=replace(base.scenario, kind=ScenarioKind.yoyo))
    validate(yoyo)
    trained = plan_ranges(yoyo)
    assert trained["yaw_rate"] == [0.0, 0.0] and trained["dive_rate"][0] < 0 < trained["dive_rate"][1]
    assert out_of_distribution(trained, yoyo, Features.increment, plan_ranges(yoyo)) == []
    spiral = replace(base, evaluate=replace(base.evaluate, leader=LeaderMode.nominal))
    lines = out_of_distribution(trained, spiral, Features.increment, plan_ranges(spiral))
    assert any("yaw rate" in line for line in lines), lines

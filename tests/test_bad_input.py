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
    assert "Error: " not in lines[0], lines[0]  # refused up front (a UserError), not a crash named by its type
    for name in names:
        assert name in lines[0], (name, lines[0])
    assert not run.exists(), sorted(p.name for p in run.iterdir())
    return lines[0]


@pytest.mark.parametrize("stage", ["generate", "train", "evaluate"])
@pytest.mark.kernel_free
def test_negative_seed_names_seed(tmp_path, stage):
    assert_refused(tmp_path, stage, "seed=-1", names=("seed",))


# (stage, overrides, the keys the one error line names); each was accepted, or failed late naming no key, before
BAD_INPUT = [
    # issue 17 item 8: mode FL's current feed-forward applied to the hydrodynamic plant
    ("evaluate", ["controller.compensate_current=true", "plant=hydro"], ("controller.compensate_current",
                                                                         "plant.kind")),
    # item 12
    ("evaluate", ["scenario=lawnmower", "scenario.lawnmower.leg_length_m=1"], ("scenario.lawnmower.leg_length_m",)),
    ("evaluate", ["formation.distance=-1"], ("formation.distance",)),
    ("evaluate", ["formation.distance=0"], ("formation.distance",)),
    # item 14: plans that fail late
    ("evaluate", ["scenario=lawnmower", "evaluate.leader=drawn", "scenario.lawnmower.leg_length_range=[1e-9,1e-9]"],
     ("scenario.lawnmower.leg_length_range",)),
    ("generate", ["generate.families=[paper,lawnmower]", "scenario.lawnmower.leg_length_range=[1e-9,1e-9]"],
     ("scenario.lawnmower.leg_length_range",)),
    ("evaluate", ["scenario=lawnmower", "scenario.min_switch_s=1e9"], ("scenario.min_switch_s",)),
    ("evaluate", ["scenario=waypoints", "scenario.min_switch_s=1e9"], ("scenario.min_switch_s",)),
    ("evaluate", ["scenario=yoyo", "scenario.min_switch_s=1e9"], ("scenario.min_switch_s",)),
    ("evaluate", ["scenario=random", "scenario.random.switch_mean_s=15"], ("scenario.random.switch_mean_s",)),
    # runaway values
    ("evaluate", ["plant=hydro", "plant.substeps=100000000"], ("plant.substeps",)),
    ("evaluate", ["evaluate.episodes=1000000000", "evaluate.chunk_episodes=10", "evaluate.save_timeseries=0"],
     ("evaluate.episodes",)),
    ("generate", ["generate.episodes=1000000000", "scenario.duration_s=120"],
     ("generate.episodes", "scenario.duration_s")),
    # messages that named the key only partly
    ("evaluate", ["scenario.random.dive_rate_max=-0.1"], ("scenario.random.dive_rate_max",)),
    ("evaluate", ["scenario=waypoints", "scenario.waypoints.leg_min_m=400"],
     ("scenario.waypoints.leg_min_m", "scenario.waypoints.leg_max_m")),
    ("evaluate", ["scenario=waypoints", "scenario.waypoints.leg_max_m=700"],
     ("scenario.waypoints.leg_max_m", "scenario.waypoints.box_m")),
    # depths (z down, >= 0)
    ("evaluate", ["scenario=yoyo", "scenario.yoyo.depth_min_m=-50", "scenario.yoyo.depth_max_m=-10"],
     ("scenario.yoyo.depth_min_m",)),
    ("evaluate", ["scenario.start=[0,0,-10,0]"], ("scenario.start",)),
    ("evaluate", ["scenario=random", "scenario.random.depth_range=[-20,50]"], ("scenario.random.depth_range",)),
    ("generate", ["generate.start_depth=[-5,30]"], ("generate.start_depth",)),
    # issue 18: the acoustic link's physics and timing
    ("evaluate", ["channel=acoustic", "channel.frequency_khz=-25"], ("channel.frequency_khz",)),
    # the other link values (zero frequency, bandwidth, bit rate, size; spreading, shipping, wind out of range) are
    # refused by the same check, in process: tests/test_acoustic.py::test_bad_link_values_are_refused_naming_the_key
    ("evaluate", ["channel=s2c", "channel.spreading=3"], ("channel.spreading",)),
    ("evaluate", ["channel=micromodem_fsk", "channel.packet_bytes=64"],
     ("channel.bitrate_bps", "channel.packet_bytes", "channel.broadcast_period_s")),
    ("evaluate", ["channel.delay_s=-0.5"], ("channel.delay_s",)),
    ("evaluate", ["channel=s2c", "channel.delay_s=0.5"], ("channel.delay_s",)),
    # issue 19: the shared medium (the slot rule is checked when the run is set up, after the config)
    ("evaluate", ["channel.mac=tdma", "channel.slot_s=0.1"], ("channel.slot_s", "channel.guard_s")),
    ("evaluate", ["channel.mac=tdma", "channel.slot_s=fast"], ("channel.slot_s",)),
    ("evaluate", ["channel.relay=true"], ("channel.relay", "channel.mac")),
    # (the reason is named too: an unknown key's Hydra error also names the key)
]


@pytest.mark.parametrize(("stage", "overrides", "names"), BAD_INPUT,
                         ids=[" ".join(o) for _, o, _ in BAD_INPUT])
@pytest.mark.kernel_free
def test_bad_input_is_refused_naming_the_key(tmp_path, stage, overrides, names):
    """Every case in process, through ``uuvgrukf.api`` (the command line's code path, without an interpreter
    start per case): a UserError naming the keys, and no run directory left."""
    from uuvgrukf import api

    run = tmp_path / "run"
    args = ["debug=tiny", f"hydra.run.dir={run}", f"paths.dataset={tmp_path / 'd.parquet'}",
            f"paths.model={tmp_path / 'm.pt'}", "evaluate.estimators=[ideal,kf]", "evaluate.progress=false",
            *overrides]
    with pytest.raises(UserError) as exc:
        getattr(api, stage)(args)
    message = str(exc.value)
    assert "\n" not in message and "Error: " not in message, message  # one line, refused up front
    for name in names:
        assert name in message, (name, message)
    assert not run.exists()


# on the command line, a few of them: one error line on stderr, exit status 2, no run directory
CLI_CASES = [BAD_INPUT[0], *(c for c in BAD_INPUT if c[0] == "generate"),
             *(c for c in BAD_INPUT if "channel=micromodem_fsk" in c[1])]


@pytest.mark.parametrize(("stage", "overrides", "names"), CLI_CASES, ids=[" ".join(o) for _, o, _ in CLI_CASES])
@pytest.mark.kernel_free
def test_bad_input_is_one_error_line_naming_the_key(tmp_path, stage, overrides, names):
    assert_refused(tmp_path, stage, "evaluate.estimators=[ideal,kf]", "evaluate.progress=false", *overrides,
                   names=names)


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
    # ten times the episodes, in chunks of the default size: no records for the ones not saved, only what every
    # episode holds to the end (its loss masks and metrics rows), which grows linearly with the episodes
    more = [memory_needed(Config(evaluate=EvaluateConfig(episodes=E, chunk_episodes=20))) for E in (200, 400, 600)]
    assert full < more[0] < 1.2 * full and more[2] - more[1] == more[1] - more[0] > 0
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

"""A recorded leader (issue 21): a track replays its plan, lat/lon equals x/y, dirty logs are refused or repaired
as documented, generate.tracks cuts windows that lie inside the files and match them, both loops agree.

Tracks are the paper's spiral (tests.conftest.helix_leader) sampled every 4 s; short runs on the numpy loop.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from tests.conftest import assert_user_error, helix_leader, run_cli, short_config
from uuvgrukf.config import EvaluateConfig, GenerateConfig, ScenarioKind, SimBackend, SimConfig
from uuvgrukf.config.checks import validate
from uuvgrukf.config.scenario import AngleUnit, JumpPolicy, ReplayAttitude, ReplayConfig, ReplayMode
from uuvgrukf.config.track import file_sha256, from_plane, load_track
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import Ideal
from uuvgrukf.sim.params import build_params, drawn_episodes, initial_state, nominal_episodes
from uuvgrukf.sim.replay import fit_for, replay_summary
from uuvgrukf.sim.rollout import RolloutInputs, rollout

PERIOD = 4.0  # the log's sampling [s]
LAT0, LON0 = 43.07, -70.71  # the first fix of the lat/lon copies


def spiral_frame(duration: float = 600.0, noise: float = 0.0, seed: int = 0) -> pd.DataFrame:
    """The paper's spiral (MATH S1) sampled every PERIOD s, positions with N(0, noise^2) per axis."""
    t = np.arange(0.0, duration + 1e-9, PERIOD)
    X = helix_leader(t)
    rng = np.random.default_rng(seed)
    pos = X[:, :3] + rng.normal(0.0, noise, (t.size, 3))
    return pd.DataFrame({"t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "psi": X[:, 4], "theta": X[:, 3]})


def write(frame: pd.DataFrame, path) -> str:
    frame.to_csv(path, index=False)
    return str(path)


def replay_config(path: str, duration: float | None = None, **replay):
    cfg = short_config(60.0, sim=SimConfig(backend=SimBackend.numpy))
    s = replace(cfg.scenario, kind=ScenarioKind.replay, duration_s=duration, replay=ReplayConfig(path=path, **replay))
    cfg = replace(cfg, scenario=s, metrics=replace(cfg.metrics, t0_s=min(100.0, s.duration_s / 2)))
    validate(cfg)
    return cfg


def plan_of(cfg):
    return build_params(cfg, nominal_episodes(cfg, 1), with_followers=False)


@pytest.mark.kernel_free
def test_a_noisy_spiral_replays_its_plan_and_the_leader_flies_it(tmp_path):
    """Sampled every 4 s with 0.1 m of noise: position within 0.2 m of the plan and yaw rate within 10 % of the
    plan's, in the plan and in the flown path, away from the ends (where the smoother sees one side only)."""
    cfg = replay_config(write(spiral_frame(noise=0.1), tmp_path / "spiral.csv"))
    assert cfg.scenario.duration_s == 600.0  # null: the track's length
    params = plan_of(cfg)
    t = np.arange(params.n_steps) * params.dt
    truth = helix_leader(t)
    inner = (t >= 40.0) & (t <= t[-1] - 40.0)  # scenario.replay.smooth_s from either end
    plan = params.plan
    assert np.linalg.norm(plan.eta[0, inner, :3] - truth[inner, :3], axis=-1).max() < 0.2
    assert np.abs(plan.eta_dot[0, inner, 4] - truth[inner, 9]).max() < 0.1 * 0.03
    assert np.abs(np.angle(np.exp(1j * (plan.eta[0, :, 4] - truth[:, 4]))))[inner].max() < 0.01
    eta0, eta_dot0 = initial_state(cfg, params)
    T = params.n_steps
    rec = rollout(params, Ideal(), eta0, eta_dot0, RolloutInputs(np.zeros(T, bool), np.zeros((1, T, 0), bool)))
    flown = rec.eta[0, :, 0]
    settled = inner & (t >= 100.0)  # after the leader's own start-up from surge U, theta = 0
    assert np.linalg.norm(flown[settled, :3] - truth[settled, :3], axis=-1).max() < 0.2
    assert np.abs(rec.eta_dot[0, settled, 0, 4] - truth[settled, 9]).max() < 0.1 * 0.03


def test_lat_lon_replays_as_the_x_y_track(tmp_path):
    """The same track as lat, lon (the tangent plane at its first fix), depth and heading in degrees."""
    frame = spiral_frame(noise=0.1)
    first = frame[["x", "y"]].to_numpy()[0]  # the tangent plane's origin: the first fix
    lat, lon = from_plane(frame.x.to_numpy() - first[0], frame.y.to_numpy() - first[1], LAT0, LON0)
    geo = pd.DataFrame({"t": frame.t, "lat": lat, "lon": lon, "depth": frame.z, "heading": np.degrees(frame.psi),
                        "u": 1.5})
    a = plan_of(replay_config(write(frame, tmp_path / "xy.csv"))).plan
    b = plan_of(replay_config(write(geo, tmp_path / "geo.csv"), latlon=True, angles=AngleUnit.deg)).plan
    assert np.abs(a.eta[..., :3] - np.append(first, 0.0) - b.eta[..., :3]).max() < 1e-6
    assert np.abs(a.eta_dot - b.eta_dot).max() < 1e-6
    assert fit_for(replace(ReplayConfig(), path=str(tmp_path / "geo.csv"), latlon=True,
                           angles=AngleUnit.deg)).track.origin == (LAT0, LON0)


def _dirty(frame: pd.DataFrame, case: str) -> pd.DataFrame:
    f = frame.copy()
    if case == "backwards":
        f.loc[[20, 21], "t"] = f.loc[[21, 20], "t"].to_numpy()
    elif case == "gap":  # 60 s without samples from t = 200 s
        f = f[(f.t <= 200) | (f.t >= 260)]
    elif case == "jump":  # a 50-m dead-reckoning fix at t = 400 s
        f.loc[f.t >= 400, "y"] += 50.0
    elif case == "degrees":
        f["psi"] = np.degrees(f["psi"])
    elif case == "radians":
        pass  # psi in radians, declared degrees below
    elif case == "not_a_number":
        f["x"] = f["x"].astype(object)
        f.loc[30, "x"] = "n/a?"
    elif case == "duplicate_time":
        f.loc[31, "t"] = f.loc[30, "t"]
    elif case == "height":
        f["z"] = -f["z"]
    return f


# (case, settings, what the one error line names besides the file)
REFUSED = [
    ("backwards", {}, ("row 22 (line 23)", "t:", "backwards")),
    ("gap", {"max_gap_s": 20.0}, ("row 52 (line 53)", "t:", "scenario.replay.max_gap_s")),
    ("jump", {"jumps": JumpPolicy.refuse}, ("row 101 (line 102)", "x, y, z", "scenario.replay.max_speed_mps")),
    ("degrees", {}, ("psi", "scenario.replay.angles=deg")),
    ("radians", {"angles": AngleUnit.deg}, ("psi", "scenario.replay.angles=rad")),
    ("not_a_number", {}, ("row 31 (line 32)", "x:", "not a number")),
    ("duplicate_time", {}, ("row 32 (line 33)", "t:", "different pose")),
    ("height", {}, ("row 1 (line 2)", "z:", "above the surface")),
]


@pytest.mark.parametrize("case,settings,names", REFUSED, ids=[c for c, _, _ in REFUSED])
def test_dirty_logs_are_refused_naming_file_row_and_key(tmp_path, case, settings, names):
    path = write(_dirty(spiral_frame(), case), tmp_path / f"{case}.csv")
    with pytest.raises(UserError) as err:
        load_track(ReplayConfig(path=path, **settings))
    message = str(err.value)
    assert "\n" not in message and message.startswith(path), message
    for name in names:
        assert name in message, (name, message)


def test_repairs_are_logged_and_recorded(tmp_path, caplog):
    """Missing values dropped and their gap bridged, exact repeats dropped, an outlier dropped, a 50-m jump
    smoothed over the 300 s before it; each logged, each in the record summary.json keeps."""
    f = spiral_frame()
    f.loc[[40, 41, 42], "x"] = np.nan  # 16 s without a usable sample
    f = pd.concat([f.iloc[:60], f.iloc[59:60], f.iloc[60:]], ignore_index=True)  # row 61 repeats row 60
    f.loc[80, "y"] += 30.0  # a spike: out and back
    f.loc[f.t >= 400, "y"] += 50.0  # the fix
    path = write(f, tmp_path / "dirty.csv")
    with caplog.at_level(logging.WARNING, logger="uuvgrukf"):
        cfg = replay_config(path)
    track = fit_for(cfg.scenario.replay).track
    kinds = [e["kind"] for e in track.events]
    assert kinds == ["missing_values", "duplicates", "gap", "outlier", "jump"], kinds
    ev = {e["kind"]: e for e in track.events}
    assert ev["missing_values"]["rows"] == [41, 42, 43] and ev["duplicates"]["rows"] == [61]
    assert ev["gap"]["gap_s"] == 16.0 and ev["outlier"]["row"] == 81
    assert abs(ev["jump"]["jump_m"] - 50.0) < 0.5 and ev["jump"]["window_s"] == 300.0
    assert len([r for r in caplog.records if "replay:" in r.getMessage()]) == 5
    speed = np.linalg.norm(np.diff(track.xyz, axis=0), axis=-1) / np.diff(track.t)
    assert speed.max() < cfg.scenario.replay.max_speed_mps
    after = track.t >= 400  # the fix is right: the samples after it are left as they were
    truth = helix_leader(track.t)
    assert np.allclose(track.xyz[after, 1], truth[after, 1] + 50.0)
    summary = replay_summary(cfg)
    assert summary["sha256"] == file_sha256(tmp_path / "dirty.csv") and summary["events"] == list(track.events)


@pytest.mark.kernel_free
def test_a_bad_track_on_the_command_line_is_one_error_line(tmp_path):
    path = write(_dirty(spiral_frame(), "gap"), tmp_path / "gap.csv")
    run = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "scenario=replay", f"scenario.replay.path={path}",
                   "scenario.replay.max_gap_s=20", f"hydra.run.dir={run}", cwd=tmp_path)
    assert_user_error(proc, path, "row 52", "scenario.replay.max_gap_s")
    assert not run.exists()


@pytest.mark.parametrize("mode", [ReplayMode.kinematic, ReplayMode.track])
@pytest.mark.kernel_free
def test_generate_cuts_windows_inside_the_tracks_that_match_them(tmp_path, mode):
    from uuvgrukf.dataset import read_dataset
    from uuvgrukf.stages.generate import run_generate

    files = [write(spiral_frame(300.0 + 100 * i, seed=i), tmp_path / f"track{i}.csv") for i in range(2)]
    cfg = short_config(60.0, sim=SimConfig(backend=SimBackend.numpy))
    cfg = replace(cfg, generate=GenerateConfig(episodes=7, families=["replay"], tracks=str(tmp_path / "track*.csv")),
                  scenario=replace(cfg.scenario, replay=ReplayConfig(mode=mode)),
                  paths=replace(cfg.paths, dataset=str(tmp_path / "d.parquet")))
    validate(cfg)
    run_generate(cfg)
    ds = read_dataset(tmp_path / "d.parquet")
    assert {r["path"] for r in ds.tracks} == set(files)
    assert all(r["sha256"] == file_sha256(r["path"]) for r in ds.tracks)
    windows = ds.episodes[ds.episodes.family == "replay"]
    assert len(windows) == 6 and windows.track.nunique() == 2
    for row in windows.itertuples():
        fit = fit_for(ReplayConfig(path=row.track, mode=mode))
        assert row.track_start_s >= 0.0 and row.track_start_s + 60.0 <= fit.track.duration_s
        t, X = ds.states(row.episode)
        truth = helix_leader(row.track_start_s + t)
        if mode is ReplayMode.kinematic:  # the leader is the resampled track
            from uuvgrukf.sim.replay import window_plan

            eta, eta_dot, *_ = window_plan(fit, row.track_start_s, True).tabulate(t)
            np.testing.assert_allclose(X, np.concatenate([eta, eta_dot], -1), rtol=0, atol=1e-12)
        else:  # the leader flies it from its start at surge U, theta = 0
            assert np.linalg.norm(X[t >= 20, :3] - truth[t >= 20, :3], axis=-1).max() < 0.1
        assert np.linalg.norm(X[:, :3] - truth[:, :3], axis=-1).max() < 0.2


def test_both_loops_agree_on_a_replay(tmp_path):
    pytest.importorskip("numba")
    from tests.test_backends import RECORDED, both, first_difference
    from uuvgrukf.config import ChannelConfig, ChannelKind

    path = write(spiral_frame(200.0, noise=0.1), tmp_path / "s.csv")
    # the acoustic link decides from the positions at each broadcast: the kinematic leader's must be the plan's
    for mode, channel in ((ReplayMode.kinematic, ChannelConfig(kind=ChannelKind.acoustic)),
                          (ReplayMode.track, ChannelConfig(loss_rate=0.3))):
        cfg = replay_config(path, 40.0, mode=mode)
        cfg = replace(cfg, evaluate=replace(EvaluateConfig(), episodes=2, estimators=["hold", "kf", "imm"],
                                            progress=False), channel=channel)
        validate(cfg)
        fast, ref = both(cfg)
        assert fast.backend == "numba" and ref.backend == "numpy"
        problems = [first_difference(n, getattr(fast, n), getattr(ref, n)) for n in RECORDED]
        problems += [first_difference(f"metrics[{n}]", fast.metrics[n], v) for n, v in ref.metrics.items()]
        problems += [first_difference(f"link[{n}]", fast.link[n], v) for n, v in (ref.link or {}).items()]
        problems = [p for p in problems if p]
        assert not problems, "\n".join(problems)


@pytest.mark.kernel_free
def test_a_kinematic_leader_is_the_recorded_motion_and_a_drawn_one_a_window(tmp_path):
    from uuvgrukf.config import LeaderMode
    from uuvgrukf.stages.coverage import plan_ranges
    from uuvgrukf.stages.evaluate import simulate

    path = write(spiral_frame(300.0, noise=0.1), tmp_path / "s.csv")
    cfg = replay_config(path, 60.0, mode=ReplayMode.kinematic, start_s=100.0)
    cfg = replace(cfg, evaluate=replace(EvaluateConfig(), episodes=2, estimators=["kf"], progress=False))
    rec = simulate(cfg, show_progress=False)[0]
    plan = plan_of(cfg).plan
    np.testing.assert_array_equal(rec.eta[:, :, 0], np.broadcast_to(plan.eta[0], rec.eta[:, :, 0].shape))
    np.testing.assert_array_equal(rec.eta_dot[:, :, 0], np.broadcast_to(plan.eta_dot[0], rec.eta_dot[:, :, 0].shape))
    assert np.linalg.norm(plan.eta[0, 0, :3] - helix_leader(100.0)[:3]) < 0.2  # from scenario.replay.start_s
    other = write(spiral_frame(300.0, seed=5), tmp_path / "other.csv")  # generate's tracks are not evaluate's
    drawn = replace(cfg, evaluate=replace(cfg.evaluate, leader=LeaderMode.drawn),
                    generate=GenerateConfig(families=["replay"], tracks=other))
    windows = drawn_episodes(drawn, range(3)).plans
    assert {p.fit.track.path for p in windows} == {path} and len({p.offset_s for p in windows}) == 3
    assert all(0.0 <= p.offset_s <= 240.0 for p in windows)  # 60-s windows of a 300-s track
    ranges = plan_ranges(drawn)  # the out-of-distribution check's ranges: every drawn window's plan
    assert 1.45 < ranges["speed"][0] <= ranges["speed"][1] < 1.55
    assert 0.027 < ranges["yaw_rate"][0] <= ranges["yaw_rate"][1] < 0.033


@pytest.mark.kernel_free
def test_a_slow_replay_is_out_of_the_gru_s_distribution_and_the_report_shows_the_track(tmp_path):
    """A 0.3-m/s track (a glider's speed) against a card trained at 1.5 m/s: the coverage check names the speed.
    The run's report has the replay section: the file, the repairs table, the track next to the flown path."""
    from uuvgrukf import api
    from uuvgrukf.config import Features
    from uuvgrukf.predictor.coverage import out_of_distribution, training_ranges
    from uuvgrukf.stages.coverage import plan_ranges

    t = np.arange(0.0, 200.0 + 1e-9, PERIOD)
    X = helix_leader(t, radius=10.0)  # U = 0.3 m/s
    frame = pd.DataFrame({"t": t, "x": X[:, 0], "y": X[:, 1], "z": X[:, 2]})
    frame.loc[[10, 11], "x"] = np.nan  # a repair for the table
    path = write(frame, tmp_path / "slow.csv")
    cfg = replay_config(path)
    card = training_ranges(helix_leader(np.arange(0.0, 1500.0, 0.1)))  # the paper's spiral at 1.5 m/s
    lines = out_of_distribution(card, cfg, Features.increment, plan_ranges(cfg))
    assert any(line.startswith("horizontal speed") for line in lines), lines
    run = api.evaluate(["debug=tiny", "scenario=replay", f"scenario.replay.path={path}", "sim.backend=numpy",
                        "evaluate.episodes=1", "evaluate.estimators=[kf]", "evaluate.progress=false"],
                       run_dir=tmp_path / "run")
    recorded = json.loads((run / "summary.json").read_text())["replay"]
    assert recorded["sha256"] == file_sha256(tmp_path / "slow.csv") and recorded["events"]
    report = api.report(run)
    text = (report / "report.md").read_text()
    section = text[text.index("## A recorded leader"):]
    assert path in section and file_sha256(tmp_path / "slow.csv") in section and "missing_values (dropped)" in section
    assert (report / "figures" / "replay_track.png").is_file() and (report / "tables" / "replay_cleaning.csv").is_file()


def test_a_window_past_the_end_and_a_stop_without_heading_are_refused(tmp_path):
    path = write(spiral_frame(300.0), tmp_path / "s.csv")
    with pytest.raises(UserError, match=r"scenario\.duration_s \(400 s.*runs past the end of .*s\.csv"):
        replay_config(path, 400.0)
    stop = spiral_frame(300.0)
    stop.loc[stop.t >= 100, ["x", "y"]] = stop.loc[stop.t == 100, ["x", "y"]].to_numpy()  # holds station from 100 s
    path = write(stop, tmp_path / "stop.csv")
    with pytest.raises(UserError) as err:
        plan_of(replay_config(path))
    assert str(err.value).startswith(path) and "row " in str(err.value) and "scenario.replay.attitude" in str(err.value)
    plan = plan_of(replay_config(path, attitude=ReplayAttitude.recorded)).plan  # the log's heading instead
    assert np.abs(plan.eta_dot[0, 1500:, :2]).max() < 0.01  # at rest after the stop's smoothing


def leader_speed(warning: str) -> float:
    return float(re.search(r"faster than the leader's ([0-9.]+) m/s", warning).group(1))


def test_the_slot_swing_warning_of_a_replay_uses_the_tracks_own_turns_and_speed(tmp_path):
    """A 1.5-m/s spiral at 0.03 rad/s: slots 10 m out swing at 0.3 m/s (no warning); 1000 m out at 30 m/s, faster
    than the track's own 1.5 m/s; a 0.3-m/s track warns at 20 m, where scenario.speed (1.5 m/s) would not."""
    from uuvgrukf.stages.evaluate import slot_swing

    cfg = replay_config(write(spiral_frame(300.0), tmp_path / "s.csv"))
    assert slot_swing(cfg) is None
    wide = replace(cfg, formation=replace(cfg.formation, distance=1000.0))
    assert "formation.distance" in slot_swing(wide)
    assert leader_speed(slot_swing(wide)) == pytest.approx(1.5, rel=0.05)
    t = np.arange(0.0, 300.0 + 1e-9, PERIOD)
    X = helix_leader(t, radius=10.0)  # 0.3 m/s at 0.03 rad/s: 10-m slots swing at 0.3 m/s; 20-m ones twice that
    slow = write(pd.DataFrame({"t": t, "x": X[:, 0], "y": X[:, 1], "z": X[:, 2]}), tmp_path / "slow.csv")
    cfg = replay_config(slow)
    far = replace(cfg, formation=replace(cfg.formation, distance=20.0))
    assert leader_speed(slot_swing(far)) == pytest.approx(0.3, rel=0.05)  # scenario.speed (1.5) would say none

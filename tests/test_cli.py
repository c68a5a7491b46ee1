"""The real CLI end to end on debug=tiny, and bad input: one-line ``error:``, exit 2, nothing written."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import assert_user_error, background, run_cli

from uuvgrukf.analysis.metrics import FOLLOWER_METRICS, METRICS

PIPELINE = background(__file__, ("generate", "debug=tiny"), ("train", "debug=tiny"),
                      ("evaluate", "debug=tiny", "hydra.run.dir=run"), kind="cli")


@pytest.fixture(scope="module")
def pipeline():
    """generate -> train -> evaluate (all five estimators) on debug=tiny in a fresh directory, each stage as a user
    runs it (the console script in its own process: the real command line's smoke test), made beside the tests
    (conftest.Background)."""
    return PIPELINE.result()[0]


def test_help_is_instant_and_imports_no_heavy_module():
    code = (
        "import sys\nsys.argv = ['uuvgrukf', '--help']\nfrom uuvgrukf.cli import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('torch', 'filterpy', 'scipy', 'hydra', 'pandas') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
    for name in ("generate", "train", "evaluate"):
        assert name in out


def test_version():
    from uuvgrukf import __version__

    proc = subprocess.run([sys.executable, "-c", "from uuvgrukf.cli import main; main()", "--version"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"uuvgrukf {__version__}", proc


def test_help_gives_each_command_one_line_and_explains_overrides_once(tmp_path):
    out = run_cli("--help", cwd=tmp_path).stdout
    commands = [ln for ln in out.splitlines() if re.match(r"^\W*(generate|train|evaluate|report)\s{2,}\S", ln)]
    assert [ln.split()[1] for ln in commands] == ["generate", "train", "evaluate", "report"], out
    panel = out[out.index(commands[0]):]
    assert panel.splitlines()[4].startswith("╰"), out  # no command's text continues on a second line
    for needle in ("KEY=VALUE", "-m sweeps", "--cfg job", "debug=tiny"):
        assert out.count(needle) == 1, (needle, out)
    stage = run_cli("evaluate", "--help", cwd=tmp_path).stdout
    assert "[KEY=VALUE]..." in stage and "uuvgrukf --help" in stage and "debug=tiny" not in stage


def test_generate_help_says_what_it_simulates(tmp_path):
    """Not only "spiral dives": generate draws every family of generate.families."""
    out = run_cli("generate", "--help", cwd=tmp_path).stdout
    assert "spiral" not in out and "generate.families" in out, out


def test_pipeline_outputs(pipeline):
    run = pipeline / "run"
    for name in ("timeseries.parquet", "metrics.parquet", "summary.json", "config.yaml"):
        assert (run / name).exists(), name
    assert not list(run.glob(".*.partial"))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["estimators"] == ["ideal", "hold", "kf", "gru", "gru_kf"] and summary["episodes"] == 2
    # the compiled loop ran (the default backend), and said how long it took and how much memory it needed
    timing = summary["timing"]
    assert summary["backend"] == "numba" and summary["peak_rss_mb"] > 50
    assert 0 < timing["rollout_s"] < timing["wall_s"] == summary["wall_s"] and timing["compile_s"] >= 0
    m = pd.read_parquet(run / "metrics.parquet")
    assert {"episode", "estimator", "vehicle", "quantity", *METRICS, *FOLLOWER_METRICS} <= set(m.columns)
    assert len(m) == 2 * 5 * 2 * 10 and set(m["vehicle"]) == {1, 2}
    ts = pd.read_parquet(run / "timeseries.parquet")
    T = 600
    assert len(ts) == 1 * 5 * 3 * T
    for c in ("x", "d_psi_dot", "e_x", "hat_psi", "broadcast", "received"):
        assert c in ts.columns
    ideal = ts[(ts.estimator == "ideal") & (ts.vehicle == 1)]
    leader = ts[(ts.estimator == "ideal") & (ts.vehicle == 0)]
    assert (ideal[["hat_x", "hat_psi"]].to_numpy() == leader[["x", "psi"]].to_numpy()).all()
    assert ts["broadcast"].sum() == 5 * 3 * 15  # t = 0, 4, ..., 56 s
    assert (ts["received"] <= ts["broadcast"]).all()
    card = json.loads((pipeline / "data/models/gru.json").read_text())
    assert card["lr_per_epoch"] == [1e-3, 1e-3]
    floor = np.repeat([0.25, 1e-4, 2.5e-3, 4e-6], [3, 2, 3, 2])  # kalman.r_gru_floor (MATH §7)
    np.testing.assert_allclose(summary["r_gru"], np.maximum(card["r_gru_raw"], floor))


def test_r_gru_floor_is_applied_at_evaluate_time(pipeline):
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[gru_kf]",
                          "kalman.r_gru_floor=[1.0,1.0,1.0,1.0]", "hydra.run.dir=floor", cwd=pipeline)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((pipeline / "floor" / "summary.json").read_text())
    card = json.loads((pipeline / "data/models/gru.json").read_text())
    np.testing.assert_allclose(summary["r_gru"], np.maximum(card["r_gru_raw"], 1.0))


def test_same_seed_same_outputs(pipeline):
    proc = run_cli("evaluate", "debug=tiny", "hydra.run.dir=run2", cwd=pipeline)
    assert proc.returncode == 0, proc.stderr[-2000:]
    a = pd.read_parquet(pipeline / "run" / "metrics.parquet")
    b = pd.read_parquet(pipeline / "run2" / "metrics.parquet")
    pd.testing.assert_frame_equal(a, b)


def test_cfg_job_prints_the_config(pipeline):
    proc = run_cli("evaluate", "debug=tiny", "--cfg", "job", cwd=pipeline)
    assert proc.returncode == 0 and "loss_rate: 0.1" in proc.stdout and "duration_s: 60.0" in proc.stdout


@pytest.mark.parametrize(
    ("stage", "override", "needle"),
    [
        ("evaluate", "scenario.duration_s=-5", "scenario.duration_s"),
        ("evaluate", "scenario.dt=0", "scenario.dt"),
        ("evaluate", "controller.h=1.0", "h*(c1 + k) > 1/4"),
        ("generate", "generate.episodes=0", "generate.episodes"),
        ("evaluate", "evaluate.estimators=[ideal,nope]", "unknown estimator 'nope'"),
        ("evaluate", "channel.loss_rate=1.5", "channel.loss_rate"),
        ("evaluate", "channel.loss_rate=-0.1", "channel.loss_rate"),
        ("evaluate", "channel.broadcast_period_s=4.05", "integer multiple"),
        ("evaluate", "channel.kind=carrier_pigeon", "channel.kind"),
        ("evaluate", "channel.los_rate=0.2", "channel.los_rate"),
        ("evaluate", "channel=carrier_pigeon", "available options in 'channel': acoustic, bernoulli, gilbert_elliott"),
        ("evaluate", "experiment=papr", "experiment/papr"),
        ("evaluate", "channel.loss_rate=0,0.1", "add --multirun"),
        ("train", "train.epochs=0", "train.epochs"),
        ("evaluate", "controller.h=1e6", "non-finite state in episode 0"),
        ("evaluate", "scenario.followers_init=[[nan,0,0,0,0,1],[0,0,0,0,0,1]]", "expected a finite number"),
    ],
)
def test_bad_config_is_a_one_line_error(pipeline, stage, override, needle):
    runs = pipeline / "data" / "runs"
    runs_before = sorted(p.name for p in runs.glob("*"))
    extra = ["paths.dataset=bad/leader.parquet"] if stage == "generate" else []
    proc = run_cli(stage, "debug=tiny", override, *extra, cwd=pipeline)
    assert_user_error(proc, needle)
    assert not (pipeline / "bad").exists()
    assert sorted(p.name for p in runs.glob("*")) == runs_before  # no run directory left behind


def test_unwritable_outputs(pipeline):
    assert_user_error(run_cli("generate", "debug=tiny", "paths.dataset=/proc/nope/leader.parquet", cwd=pipeline),
                      "/proc/nope")
    assert_user_error(run_cli("evaluate", "debug=tiny", "evaluate.estimators=[ideal]",
                                     "hydra.run.dir=/proc/nope/run", cwd=pipeline), "/proc/nope")


def test_gru_estimator_without_checkpoint_or_with_wrong_features(pipeline):
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[gru_kf]", "paths.model=none/gru.pt",
                   "hydra.run.dir=fail1", cwd=pipeline)
    assert_user_error(proc, "uuvgrukf train")
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[gru]", "predictor.features=absolute",
                   "hydra.run.dir=fail2", cwd=pipeline)
    assert_user_error(proc, "predictor.features")
    assert not (pipeline / "fail1").exists() and not (pipeline / "fail2").exists()


def test_missing_dataset_for_train(tmp_path):
    assert_user_error(run_cli("train", "debug=tiny", cwd=tmp_path), "uuvgrukf generate")
    assert not (tmp_path / "data" / "models").exists() or not list((tmp_path / "data" / "models").iterdir())


@pytest.mark.slow  # the fast suite checks the same in tests/test_imports.py (an evaluate without a GRU estimator)
def test_estimators_without_a_model_never_import_torch(pipeline):
    code = (
        "import sys\nfrom uuvgrukf.tasks import run_stage\n"
        "rc = run_stage('evaluate', ['debug=tiny', 'evaluate.estimators=[ideal,hold,kf]', 'paths.model=none.pt',"
        " 'hydra.run.dir=notorch'])\n"
        "print(rc, 'torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=pipeline, capture_output=True, text=True)
    assert out.stdout.strip().splitlines()[-1] == "0 False", out.stdout[-1000:] + out.stderr[-1000:]
    assert (pipeline / "notorch" / "summary.json").exists()


def test_chunked_evaluation_gives_the_same_results(pipeline, monkeypatch):
    """In process, through the command line's code path (uuvgrukf.api -> uuvgrukf.tasks.run)."""
    from uuvgrukf import api

    monkeypatch.chdir(pipeline)
    base = ["debug=tiny", "evaluate.episodes=5", "evaluate.save_timeseries=3",
            "evaluate.estimators=[ideal,kf,gru_kf]", "channel.loss_rate=0.3", "evaluate.progress=false"]
    api.evaluate([*base, "hydra.run.dir=one"])
    api.evaluate([*base, "evaluate.chunk_episodes=2", "hydra.run.dir=chunks"])
    for name in ("metrics.parquet", "timeseries.parquet"):
        a, b = (pd.read_parquet(pipeline / d / name) for d in ("one", "chunks"))
        # equal up to the GRU's float32 arithmetic, whose rounding depends on the batch size (~1e-9 relative)
        pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-6, atol=1e-10)
    assert sorted(pd.read_parquet(pipeline / "chunks" / "timeseries.parquet")["episode"].unique()) == [0, 1, 2]


def _run_dirs(cwd):
    return sorted(str(p.relative_to(cwd)) for p in (cwd / "data").glob("*/*/*") if p.is_dir())


@pytest.mark.parametrize(
    ("stage", "args"),
    [
        ("generate", ["seed=-1", "paths.dataset=bad/leader.parquet"]),
        ("train", ["seed=-1", "paths.model=bad/gru.pt"]),
        # beyond memory: numpy's MemoryError, or evaluate's own estimate
        ("evaluate", ["scenario.duration_s=1e13", "metrics.t0_s=20"]),
    ],
)
def test_a_failing_run_is_one_line_and_leaves_no_run_directory(pipeline, stage, args):
    before = _run_dirs(pipeline)
    assert_user_error(run_cli(stage, "debug=tiny", *args, cwd=pipeline))
    assert _run_dirs(pipeline) == before and not (pipeline / "bad").exists()


@pytest.mark.parametrize(
    ("exc", "line"),
    [
        (RuntimeError("boom"), "error: RuntimeError: boom"),  # a bug: the type says what happened
        (KeyError("x"), "error: KeyError: 'x'"),
        (MemoryError("Unable to allocate 728. TiB"), "error: out of memory: Unable to allocate 728. TiB"),
        (OSError(28, "No space left on device", "data/x"), "error: [Errno 28] No space left on device: 'data/x'"),
    ],
    ids=["RuntimeError", "KeyError", "MemoryError", "OSError"],
)
def test_any_exception_is_one_line_and_removes_the_directories_the_run_made(tmp_path, monkeypatch, exc, line):
    """In process, through the stage's own code path (uuvgrukf.tasks.run maps the exception and removes what the
    run made); a process's exit status 2 and error line: test_api.py::test_the_message_is_the_line_the_cli_prints."""
    import uuvgrukf.stages.generate as g

    def boom(cfg):
        Path("new/deep/run/partial.txt").write_text("half")  # run_cli runs in tmp_path
        raise exc

    monkeypatch.setattr(g, "run_generate", boom)
    proc = run_cli("generate", "debug=tiny", "hydra.run.dir=new/deep/run", cwd=tmp_path)
    assert_user_error(proc)
    assert proc.stderr.strip() == line
    assert list(tmp_path.iterdir()) == []  # the run directory and the parents it made


def test_a_directory_that_existed_is_never_removed(pipeline, tmp_path):
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    assert_user_error(run_cli("evaluate", "debug=tiny", "channel.loss_rate=1.5", f"hydra.run.dir={keep}",
                              cwd=pipeline), "channel.loss_rate")
    assert sorted(p.name for p in keep.iterdir()) == ["notes.txt"]  # Hydra's .hydra/ and log were new: gone
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_user_error(run_cli("generate", "debug=tiny", "generate.episodes=0", "hydra.run.dir=.", cwd=empty),
                      "generate.episodes")
    assert empty.is_dir() and list(empty.iterdir()) == []
    (keep / ".hydra").mkdir()  # a rerun into an earlier run's directory keeps that run's record
    (keep / ".hydra" / "config.yaml").write_text("seed: 0\n")
    assert_user_error(run_cli("evaluate", "debug=tiny", "channel.loss_rate=1.5", f"hydra.run.dir={keep}",
                              cwd=pipeline))
    assert (keep / ".hydra" / "config.yaml").exists() and (keep / "notes.txt").exists()

"""Hydra multirun sweeps: failures stay per job, parallel launchers run jobs with one thread."""

import json

import pytest
from conftest import run_cli


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The sweeps' working directory. Their estimators (ideal, kf) need neither a dataset nor a model."""
    return tmp_path_factory.mktemp("sweep")


def test_a_failing_job_leaves_the_others_intact(trained):
    proc = run_cli("evaluate", "-m", "debug=tiny", "evaluate.estimators=[ideal,kf]",
                   "channel.loss_rate=0.2,1.5", "hydra.sweep.dir=basic", cwd=trained)
    assert proc.returncode == 2
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: 1 sweep job(s) failed; job 1") and "loss_rate" in err[0]
    assert (trained / "basic/0/summary.json").exists()
    failure = json.loads((trained / "basic/1/error.json").read_text())
    assert "channel.loss_rate=1.5" in failure["overrides"] and not (trained / "basic/1/summary.json").exists()
    summary = json.loads((trained / "basic/0/summary.json").read_text())
    assert summary["channel"]["loss_rate"] == 0.2
    assert summary["sweep"] == {"keys": ["channel.loss_rate"], "values": {"channel.loss_rate": 0.2}}


def test_each_job_records_the_swept_keys_and_its_values(trained):
    proc = run_cli("evaluate", "-m", "debug=tiny", "evaluate.estimators=[ideal]", "evaluate.episodes=1",
                   "channel=bernoulli,gilbert_elliott", "seed=range(3,5)", "hydra.sweep.dir=two", cwd=trained)
    assert proc.returncode == 0, proc.stderr[-2000:]
    jobs = [("bernoulli", 3), ("bernoulli", 4), ("gilbert_elliott", 3), ("gilbert_elliott", 4)]
    for job, (channel, seed) in enumerate(jobs):
        summary = json.loads((trained / f"two/{job}/summary.json").read_text())
        # debug=tiny and the estimators are overrides of every job, not swept
        assert summary["sweep"] == {"keys": ["channel", "seed"], "values": {"channel": channel, "seed": seed}}
        assert summary["overrides"] == ["debug=tiny", "evaluate.estimators=[ideal]", "evaluate.episodes=1",
                                        f"channel={channel}", f"seed={seed}"]
        assert summary["channel"]["kind"] == channel and summary["seed"] == seed


@pytest.mark.slow
def test_submitit_local_sweep_runs_jobs_with_one_thread(trained):
    proc = run_cli("evaluate", "-m", "debug=tiny", "evaluate.estimators=[ideal,kf]", "channel.loss_rate=0.1,0.3",
                   "hydra/launcher=local_submitit", "hydra.sweep.dir=sub", cwd=trained, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for job, rate in ((0, 0.1), (1, 0.3)):
        summary = json.loads((trained / f"sub/{job}/summary.json").read_text())
        assert summary["channel"]["loss_rate"] == rate and summary["threads"] == 1
        assert summary["sweep"] == {"keys": ["channel.loss_rate"], "values": {"channel.loss_rate": rate}}

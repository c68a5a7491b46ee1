"""Imports only where needed (issue 22, around the kernel): the command line and the evaluate stage load neither
torch (about 1.3 s and 190 MB, for the GRU estimators only) nor scipy.stats (about 1 s; the one number evaluate
needs from it, the t quantile, comes from scipy.special), each checked in a fresh interpreter."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from scipy.stats import t as student_t

from uuvgrukf.analysis.metrics import t975

HEAVY = ("torch", "scipy.stats")


def loaded_after(code: str, cwd: Path | None = None) -> dict:
    """Run ``code`` in a fresh interpreter; which of :data:`HEAVY` (and scipy.special) it left in sys.modules."""
    probe = (f"{code}\nimport json, sys\n"
             "print(json.dumps({m: m in sys.modules for m in ('torch', 'scipy.stats', 'scipy.special')}))")
    proc = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("modules", [
    "uuvgrukf.cli",
    "uuvgrukf.tasks, uuvgrukf.stages.evaluate, uuvgrukf.estimators.registry, uuvgrukf.analysis.stats, "
    "uuvgrukf.sim.fast",
])
def test_importing_the_command_line_or_the_evaluate_stage_loads_neither_torch_nor_scipy_stats(modules):
    loaded = loaded_after(f"import {modules}")
    assert not any(loaded[m] for m in HEAVY), loaded


def test_an_evaluate_without_a_gru_estimator_loads_neither(tmp_path):
    """hold and kf on debug=tiny, no model on disk: the run computes its intervals (the t quantile of the
    signed min_depth_m: scipy.special) and never imports torch or scipy.stats."""
    code = ("from uuvgrukf.tasks import run_stage\n"
            "assert run_stage('evaluate', ['debug=tiny', 'evaluate.estimators=[hold,kf]', 'paths.model=none.pt', "
            "'hydra.run.dir=run', 'evaluate.progress=false']) == 0")
    loaded = loaded_after(code, cwd=tmp_path)
    assert not any(loaded[m] for m in HEAVY), loaded
    assert loaded["scipy.special"]  # the Student-t interval ran
    depth = json.loads((tmp_path / "run" / "summary.json").read_text())["summary"]["kf"]["min_depth_m"]
    assert depth["n"] == 2 and depth["ci95"][0] <= depth["mean"] <= depth["ci95"][1]


def test_an_evaluate_with_gru_estimators_on_a_checkpoint_with_its_sidecar_loads_neither(tmp_path):
    """gru and gru_kf on debug=tiny: the GRU comes from the checkpoint's sidecar (numpy), torch is never imported."""
    import numpy as np
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    from uuvgrukf import config
    from uuvgrukf.predictor.checkpoint import save_checkpoint
    from uuvgrukf.predictor.features import Normaliser
    from uuvgrukf.predictor.model import GRUPredictor

    with initialize_config_module("uuvgrukf.conf", version_base="1.3"):
        p = config.load(OmegaConf.to_container(compose("evaluate", overrides=["debug=tiny"]), resolve=True)).predictor
    norm = Normaliser(np.zeros(10), np.ones(10), np.zeros(10), np.full(10, 1e-3))
    save_checkpoint(tmp_path / "gru.pt", {
        "state_dict": GRUPredictor(10, p.hidden, p.layers, 10).state_dict(), "predictor": config.to_dict(p),
        "normaliser": norm.to_dict(), "r_gru": [1.0] * 10, "r_gru_raw": [1.0] * 10})
    code = ("from uuvgrukf.tasks import run_stage\n"
            "assert run_stage('evaluate', ['debug=tiny', 'evaluate.estimators=[kf,gru,gru_kf]', 'paths.model=gru.pt', "
            "'hydra.run.dir=run', 'evaluate.progress=false']) == 0")
    loaded = loaded_after(code, cwd=tmp_path)
    assert not any(loaded[m] for m in HEAVY), loaded
    assert set(json.loads((tmp_path / "run" / "summary.json").read_text())["summary"]) >= {"gru", "gru_kf"}


def test_the_t_quantile_is_scipy_stats_own():
    """t975 is the number scipy.stats.t.ppf(0.975, dof) gives, to the last bit, at every dof evaluate meets."""
    for dof in (*range(1, 300), 1000, 10_000, 1_000_000):
        assert t975(dof) == student_t.ppf(0.975, dof), dof

"""Threads (issue 17): the default is the physical cores the process may run on, torch's OpenMP waits passively,
and the compiled loop's rows are split into more blocks than threads without changing a single bit."""

from __future__ import annotations

import itertools
import os
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import background

from tests.conftest import short_config
from uuvgrukf import runtime
from uuvgrukf.config import EvaluateConfig
from uuvgrukf.sim.fast import BLOCKS_PER_THREAD, row_blocks
from uuvgrukf.stages import evaluate


def fake_sysfs(root, siblings: dict[int, str]):
    for cpu, text in siblings.items():
        (root / f"cpu{cpu}" / "topology").mkdir(parents=True)
        (root / f"cpu{cpu}" / "topology" / "thread_siblings_list").write_text(text + "\n")
    return root


def test_default_threads_counts_each_physical_core_of_the_affinity_once(tmp_path):
    sysfs = fake_sysfs(tmp_path, {0: "0,2", 1: "1,3", 2: "0,2", 3: "1,3"})  # 2 cores, 2 hardware threads each
    assert runtime.default_threads({0, 1, 2, 3}, sysfs) == 2
    assert runtime.default_threads({0, 2}, sysfs) == 1
    assert runtime.default_threads({0, 1}, sysfs) == 2
    assert runtime.default_threads({5, 6, 7}, tmp_path / "none") == 3  # no topology: every CPU counts


def test_unset_threads_follow_the_affinity_not_the_machine(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})  # e.g. taskset -c 0, a SLURM one-CPU job
    monkeypatch.setattr(runtime, "_threads", None)
    assert runtime.resolve_threads(None, parallel_job=False) == 1
    assert runtime.loop_threads(100) == 1
    assert runtime.resolve_threads(3, parallel_job=False) == 3 and runtime.resolve_threads(None, True) == 1


def _torch_import_probe(preset: str | None, entry: str):
    """``import entry`` in a fresh interpreter with OMP_WAIT_POLICY unset or ``preset``, failing should torch be
    imported before the variable is set; it prints the variable. A subprocess alone: run from the session's start,
    beside the kernel's warm-up (conftest.Background)."""
    code = (f"import os, sys, builtins; real = builtins.__import__\n"
            f"def imp(name, *a, **k):\n"
            f"    if name == 'torch' and 'torch' not in sys.modules:\n"
            f"        assert os.environ.get('OMP_WAIT_POLICY'), 'torch imported before OMP_WAIT_POLICY was set'\n"
            f"    return real(name, *a, **k)\n"
            f"builtins.__import__ = imp\nimport {entry}\nprint(os.environ.get('OMP_WAIT_POLICY'))")
    env = ["OMP_WAIT_POLICY=" + preset] if preset else ["-u", "OMP_WAIT_POLICY"]
    return background(__file__, ["env", *env, sys.executable, "-c", code], kind="argv", at_start=True)


PRESETS, ENTRIES = [None, "ACTIVE"], ["uuvgrukf.tasks", "uuvgrukf.stages.train"]
PROBES = {(preset, entry): _torch_import_probe(preset, entry) for preset in PRESETS for entry in ENTRIES}


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("entry", ENTRIES)
def test_openmp_waits_passively_unless_told_otherwise_set_before_torch(preset, entry):
    """Every entry point, a stage module imported directly included (it imports torch at the top), sets
    OMP_WAIT_POLICY before torch is imported (OpenMP reads it then): the package's import does it."""
    (out,) = PROBES[(preset, entry)].result()[1]  # exit status 0: torch came after the variable
    assert out.stdout.split()[-1] == (preset or "PASSIVE")


@pytest.mark.parametrize("B", [1, 5, 100, 101])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_row_blocks_cover_the_rows_in_more_blocks_than_threads(B, n):
    blocks = row_blocks(B, n)
    assert blocks[0][0] == 0 and blocks[-1][1] == B
    assert all(b0 < b1 for b0, b1 in blocks) and all(a[1] == b[0] for a, b in itertools.pairwise(blocks))
    assert len(blocks) == (1 if n == 1 else min(B, n * BLOCKS_PER_THREAD))


def test_the_partition_leaves_every_number_unchanged(monkeypatch):
    """Rows grouped by estimator (ideal, hold, kf, imm), 3 episodes each: 1, 2 and 3 threads (4, 8 and 12
    blocks of unequal work) give bit-identical records and metrics."""
    cfg = short_config(20.0, evaluate=replace(EvaluateConfig(), episodes=3, estimators=["ideal", "hold", "kf", "imm"],
                                              progress=False))
    runs = []
    for n in (1, 2, 3):
        monkeypatch.setattr(runtime, "_threads", n)
        runs.append(evaluate.simulate(cfg, show_progress=False)[0])
    ref = runs[0]
    for rec in runs[1:]:
        for name in ("eta", "eta_dot", "eta_d", "u_lin", "tau", "hat"):
            np.testing.assert_array_equal(getattr(rec, name), getattr(ref, name), err_msg=name)
        for name, v in ref.metrics.items():
            np.testing.assert_array_equal(rec.metrics[name], v, err_msg=f"metrics[{name}]")

"""Shared test helpers: small configs, a helix leader trajectory, and the real CLI in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uuvgrukf.config import Config

REPO = Path(__file__).resolve().parents[1]

# Modules whose tests never run the compiled loop in this process (nor in a process they start on the checkout's
# cache): they run first, with the tests marked ``kernel_free``, while a background process compiles the kernel's
# variants into numba's cache (a fresh clone's cold compiles, minutes on one core, then cost the suite little). A
# module listed wrongly compiles for itself; the first other test waits for the background process, so that no
# two processes write numba's cache index of one function at once (its read-modify-write would lose an entry).
KERNEL_FREE = frozenset(f"test_{name}.py" for name in (
    "install", "numba_cache", "training", "acoustic", "interrupt", "train_schedule", "train_stage",
    "config_defaults", "formation", "layers", "kinematics", "features", "mirror", "channel", "hydra_argv",
    "streams", "io", "current", "stats_rows", "cli_exit"))
# the loop's variants the suite runs (uuvgrukf.sim.kernels_nb.kernel: plant=fl or hydro, with or without an IMM
# row), each compiled by a short run of the default configuration
WARM_KERNEL = """
from dataclasses import replace
from uuvgrukf.config import Config
from uuvgrukf.config.groups import PlantConfig, PlantKind
from uuvgrukf.stages.evaluate import simulate
c = Config()
c = replace(c, scenario=replace(c.scenario, duration_s=5.0),
            evaluate=replace(c.evaluate, estimators=['ideal', 'hold', 'kf'], episodes=1, progress=False))
for cfg in (c, replace(c, evaluate=replace(c.evaluate, estimators=['ideal', 'imm'])),
            replace(c, plant=PlantConfig(kind=PlantKind.hydro))):
    simulate(cfg, show_progress=False)
"""
_warm: dict[str, subprocess.Popen] = {}


def _early(item) -> bool:
    return item.path.name in KERNEL_FREE or item.get_closest_marker("kernel_free") is not None


def pytest_collection_modifyitems(config, items):
    """The kernel-free tests first (in their order), and the kernel compiled beside them when the session also
    runs others."""
    early = [i for i in items if _early(i)]
    rest = [i for i in items if not _early(i)]
    items[:] = early + rest
    if early and rest and not config.option.collectonly:
        _warm["proc"] = subprocess.Popen([sys.executable, "-c", WARM_KERNEL], cwd=REPO, stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Before the first test that may run the compiled loop: wait for the background compile (numba then loads
    the kernel from its cache). Should it have failed, the test compiles the kernel itself and reports why."""
    proc = _warm.get("proc")
    if proc is not None and not _early(item):
        proc.wait()
        _warm.pop("proc")


def pytest_sessionfinish(session):
    proc = _warm.pop("proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def short_config(duration_s: float = 60.0, **groups) -> Config:
    """The default config cut to ``duration_s``; metrics start at min(100 s, duration / 2)."""
    cfg = Config()
    cfg = replace(cfg, scenario=replace(cfg.scenario, duration_s=duration_s),
                  metrics=replace(cfg.metrics, t0_s=min(cfg.metrics.t0_s, duration_s / 2)))
    return replace(cfg, **groups) if groups else cfg


def helix_leader(
    t, radius: float = 50.0, yaw_rate: float = 0.03, dive_rate: float = 0.1, psi0: float = 0.0,
    centre: tuple[float, float] | None = None, z0: float = 10.0, wobble: float = 0.0,
) -> np.ndarray:
    """A leader on a spiral dive (MATH §7 S1) as X = [eta; eta_dot], heading along the path.

    psi = psi0 + yaw_rate t + wobble sin(0.05 t) (``wobble`` adds a non-steady yaw rate); the circle's
    ``centre`` defaults to the one that puts the leader at the origin at t = 0 (MATH S1: (0, R_t) for
    psi0 = 0); theta = -atan(dive_rate / (radius yaw_rate)) is constant. Shapes: ``(...) -> (..., 10)``.
    """
    t = np.asarray(t, dtype=float)
    xc, yc = (-radius * np.sin(psi0), radius * np.cos(psi0)) if centre is None else centre
    psi = psi0 + yaw_rate * t + wobble * np.sin(0.05 * t)
    psi_dot = yaw_rate + 0.05 * wobble * np.cos(0.05 * t)
    theta = np.full_like(t, -np.arctan(dive_rate / (radius * yaw_rate)))
    speed = radius * psi_dot  # horizontal speed along the path
    return np.stack(
        [
            xc + radius * np.sin(psi), yc - radius * np.cos(psi), z0 + dive_rate * t, theta, psi,
            speed * np.cos(psi), speed * np.sin(psi), np.full_like(t, dive_rate), np.zeros_like(t), psi_dot,
        ],
        -1,
    )


def run_cli_process(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``uuvgrukf ARGS`` as a user runs it (a fresh process, the console script's entry point): for what only a
    process shows (the console script, ``--help``, the imports a command makes, signals)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-c", "from uuvgrukf.cli import main; main()", *args],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env,
    )


def run_cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``uuvgrukf ARGS`` in this process, through the command's own code after Typer's parsing: a stage runs
    :func:`uuvgrukf.tasks.run_stage` (the config, the run directory, the one-line error, the exit status; sweeps
    too), ``report`` the command's function itself; stdout and stderr captured, in ``cwd``. It saves each call the
    interpreter start, the imports and the compiled kernel's load of :func:`run_cli_process` (``--help`` goes
    there)."""
    import contextlib
    import io

    if not args or args[0] not in ("generate", "train", "evaluate", "report") or "--help" in args:
        return run_cli_process(*args, cwd=cwd, timeout=timeout)
    import typer

    from uuvgrukf import cli
    from uuvgrukf.tasks import run_stage

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            if args[0] == "report":
                rest, target = list(args[1:]), None
                if "--out" in rest:
                    i = rest.index("--out")
                    target, rest = Path(rest[i + 1]), rest[:i] + rest[i + 2:]
                try:
                    cli.report([Path(a) for a in rest], target)
                    code = 0
                except typer.Exit as exc:
                    code = exc.exit_code
            else:
                code = run_stage(args[0], list(args[1:]))
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def assert_user_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit status 2, one ``error: ...`` line on stderr, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.fixture
def tiny_args() -> list[str]:
    return ["debug=tiny"]

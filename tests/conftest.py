"""Shared test helpers: small configs, a helix leader trajectory, the CLI in process and in a subprocess; and the
session's use of two cores: the kernel-free tests first while a second process compiles the kernel, then the
:class:`Background` jobs (what module fixtures only read) made beside the tests."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Sequence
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
    "numba_cache", "training", "acoustic", "interrupt", "train_schedule", "train_stage",
    "config_defaults", "formation", "layers", "kinematics", "features", "mirror", "channel", "hydra_argv",
    "streams", "io", "current", "stats_rows", "cli_exit", "kalman", "controller", "current_gm"))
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
_session: dict = {}  # the warm-up process, the job processes running, the jobs' directory, "stop"


def _early(item) -> bool:
    return item.path.name in KERNEL_FREE or item.get_closest_marker("kernel_free") is not None


def pytest_collection_modifyitems(config, items):
    """The kernel-free tests first (in their order); when the session also runs others, the kernel compiled beside
    them, then the :class:`Background` jobs of the modules the session runs, in the order it reaches them."""
    early = [i for i in items if _early(i)]
    rest = [i for i in items if not _early(i)]
    items[:] = early + rest
    if not (early and rest) or config.option.collectonly:
        return
    warm = subprocess.Popen([sys.executable, "-c", WARM_KERNEL], cwd=REPO, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    order = list(dict.fromkeys(i.path.name for i in items))
    jobs = sorted((j for j in _JOBS if j.module in order), key=lambda j: order.index(j.module))
    for job in jobs:
        job.scheduled = True
    _session["warm"] = warm
    for after, part in ((None, [j for j in jobs if j.at_start]), (warm, [j for j in jobs if not j.at_start])):
        threading.Thread(target=_run_jobs, args=(after, part), daemon=True).start()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Before the first test that may run the compiled loop: wait for the background compile (numba then loads
    the kernel from its cache). Should it have failed, the test compiles the kernel itself and reports why."""
    warm = _session.get("warm")
    if warm is not None and not _early(item):
        try:
            warm.wait(timeout=1200)
        except subprocess.TimeoutExpired:
            warm.kill()
        _session.pop("warm")


def pytest_sessionfinish(session):
    _session["stop"] = True  # the runners start no further job
    for proc in [_session.pop("warm", None), *_session.get("procs", ())]:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
    if "base" in _session:
        shutil.rmtree(_session.pop("base"), ignore_errors=True)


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


_CLI_ENV = {"PYTHONWARNINGS": "ignore", "COLUMNS": "200"}


def _cli_argv(args: Sequence[str]) -> list[str]:
    return [sys.executable, "-c", "from uuvgrukf.cli import main; main()", *args]


def run_cli_process(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``uuvgrukf ARGS`` as a user runs it (a fresh process, the console script's entry point): for what only a
    process shows (the console script, ``--help``, the imports a command makes, signals)."""
    return subprocess.run(_cli_argv(args), cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **_CLI_ENV})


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


_JOBS: list[Background] = []
JOB = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from conftest import run_cli
out, cwd, commands = Path(sys.argv[2]), Path(sys.argv[3]), json.loads(sys.argv[4])
done = []
for command in commands:
    proc = run_cli(*command, cwd=cwd)
    done.append([proc.returncode, proc.stdout, proc.stderr])
    if proc.returncode:
        break
out.write_text(json.dumps(done))
"""


def _spawn(argv: list[str], cwd: Path, env: dict[str, str], timeout: float = 600) -> subprocess.CompletedProcess:
    """``argv`` to its end (killed after ``timeout`` seconds, or at the session's end should it still run then)."""
    proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _session.setdefault("procs", set()).add(proc)
    try:
        if _session.get("stop"):  # the session ended as this process started
            proc.kill()
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            err += f"\n(killed after {timeout} s)"
    finally:
        _session["procs"].discard(proc)
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


class Background:
    """Commands whose outputs a test only reads (runs, a trained model, reports, a compile probe), run beside the
    tests so that the second core makes them while the first runs the tests before. A module declares its jobs at
    import (:func:`background`); :meth:`result` waits for one, or, where the session did not schedule it (a module
    run alone), runs it there and then. The session schedules the jobs of the modules it runs: after the kernel's
    warm-up, one at a time in the order it reaches their modules; ``at_start`` ones from its start, beside the
    warm-up (only what never reads or writes the checkout's kernel cache).

    ``kind``: "stages", every command a ``uuvgrukf`` command line, all of them in one job process (:func:`run_cli`;
    in this process when run there and then); "cli", each in a process of its own (:func:`run_cli_process`: what a
    user runs); "argv", each a whole command line, run with ``env`` added to the environment. ``{cwd}`` in the
    commands and in ``env`` is the job's new working directory."""

    def __init__(self, module: str, commands: Sequence[Sequence[str]], kind: str, env: dict[str, str] | None,
                 at_start: bool):
        assert kind in ("stages", "cli", "argv"), kind
        self.module, self.commands, self.kind = Path(module).name, [list(c) for c in commands], kind
        self.env, self.at_start = dict(env or {}), at_start
        self.scheduled, self.done = False, threading.Event()
        self.cwd: Path | None = None
        self.procs: list[subprocess.CompletedProcess] = []
        self.error: str | None = None

    def run(self, aside: bool) -> None:
        """Run the commands in a new directory; ``aside``: in a runner thread (so in processes of their own)."""
        if "base" not in _session:
            _session["base"] = tempfile.mkdtemp(prefix="uuvgrukf-jobs-")
        self.cwd = Path(tempfile.mkdtemp(dir=_session["base"]))
        commands = [[a.replace("{cwd}", str(self.cwd)) for a in c] for c in self.commands]
        env = {**os.environ, **{k: v.replace("{cwd}", str(self.cwd)) for k, v in self.env.items()}}
        if self.kind == "stages" and aside:
            out = self.cwd / ".job.json"
            argv = [sys.executable, "-c", JOB, str(REPO / "tests"), str(out), str(self.cwd), json.dumps(commands)]
            proc = _spawn(argv, self.cwd, {**env, **_CLI_ENV})
            if proc.returncode:
                self.error = f"job process of {self.module} failed (exit {proc.returncode}): {proc.stderr[-3000:]}"
                return
            self.procs = [subprocess.CompletedProcess(c, code, o, e)
                          for c, (code, o, e) in zip(commands, json.loads(out.read_text()), strict=False)]
            return
        for command in commands:
            if self.kind == "stages":
                self.procs.append(run_cli(*command, cwd=self.cwd))
            else:
                argv = _cli_argv(command) if self.kind == "cli" else command
                self.procs.append(_spawn(argv, self.cwd, {**env, **_CLI_ENV} if self.kind == "cli" else env))
            if self.procs[-1].returncode:
                break

    def result(self) -> tuple[Path, list[subprocess.CompletedProcess]]:
        """The working directory and each command's CompletedProcess; fails on the first that did not exit 0."""
        if self.scheduled:
            self.done.wait()
        elif not self.done.is_set():
            self.run(aside=False)
            self.done.set()
        assert self.error is None, self.error
        for proc in self.procs:
            assert proc.returncode == 0, (proc.args, proc.stdout[-2000:], proc.stderr[-3000:])
        assert len(self.procs) == len(self.commands)
        return self.cwd, self.procs


def _run_jobs(after: subprocess.Popen | None, jobs: list[Background]) -> None:
    """``jobs`` one at a time, once ``after`` (the kernel's warm-up) has ended."""
    if after is not None:
        after.wait()
    for job in jobs:
        if _session.get("stop"):
            job.error = "the session ended before this job ran"
            job.done.set()
            continue
        try:
            job.run(aside=True)
        except Exception as exc:  # reported by the test that waits for the job
            job.error = f"{type(exc).__name__}: {exc}"
        finally:
            job.done.set()


def background(module: str, *commands: Sequence[str], kind: str = "stages", env: dict[str, str] | None = None,
               at_start: bool = False) -> Background:
    """Declare a :class:`Background` job of ``module`` (its ``__file__``): ``commands`` run in order in one new
    directory; the first that fails ends the job."""
    job = Background(module, commands, kind, env, at_start)
    sys.modules.get("conftest", sys.modules[__name__])._JOBS.append(job)
    return job


@pytest.fixture
def tiny_args() -> list[str]:
    return ["debug=tiny"]

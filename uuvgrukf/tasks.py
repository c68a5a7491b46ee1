"""Hydra task functions of the stages, and the runner that the Typer commands call (DESIGN §10).

The task functions are module-level so that launchers (joblib, submitit, Ray) can pickle them. This is the
only module, with ``cli.py``, that touches Hydra or OmegaConf: each task turns the composed config into a
typed :class:`uuvgrukf.config.Config` once and hands it to ``run_<stage>``.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from uuvgrukf import config, runtime
from uuvgrukf.errors import UserError

log = logging.getLogger("uuvgrukf")
FAILURES_ENV = "UUVGRUKF_FAILURES"
HYDRA_FILES = {".hydra", "generate.log", "train.log", "evaluate.log"}


class StageFailed(BaseException):
    """A single run failed on bad input: the CLI prints ``error: <message>`` and exits with status 2."""


def _runner(stage: str, info: runtime.RunInfo):
    if stage == "generate":
        from uuvgrukf.stages.generate import run_generate

        return lambda cfg, out: run_generate(cfg)
    if stage == "train":
        from uuvgrukf.stages.train import run_train

        return lambda cfg, out: run_train(cfg)
    from uuvgrukf.stages.evaluate import run_evaluate

    return lambda cfg, out: run_evaluate(cfg, out, info)


def _is_parallel_launcher(hc) -> bool:
    target = str(hc.launcher.get("_target_", ""))
    return "BasicLauncher" not in target


def _task(stage: str, dcfg: DictConfig) -> dict | None:
    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    out_dir = Path(hc.runtime.output_dir)
    try:
        cfg = config.load(OmegaConf.to_container(dcfg, resolve=True))
        threads = runtime.resolve_threads(cfg.threads, multirun and _is_parallel_launcher(hc))
        runtime.apply_threads(threads, torch=stage == "train")
        info = runtime.RunInfo(threads=threads, overrides=[str(o) for o in hc.overrides.task])
        return _runner(stage, info)(cfg, out_dir)
    except UserError as exc:
        message = str(exc)
        if not multirun:
            _remove_if_only_hydra(out_dir)
            raise StageFailed(message) from None
        # a sweep keeps going: record the failure beside the job's outputs and for the CLI
        log.error("error: %s", message)
        failure = {"job": hc.job.num, "overrides": list(hc.overrides.task), "error": message}
        with contextlib.suppress(OSError):
            (out_dir / "error.json").write_text(json.dumps(failure, indent=2) + "\n")
        if os.environ.get(FAILURES_ENV):
            with contextlib.suppress(OSError), open(os.environ[FAILURES_ENV], "a") as fh:
                fh.write(json.dumps(failure) + "\n")
        return {"error": message}


def _remove_if_only_hydra(out_dir: Path) -> None:
    """A failed single run leaves no run directory behind (only Hydra's own files would be in it)."""
    try:
        entries = {p.name for p in out_dir.iterdir()}
    except OSError:
        return
    if entries <= HYDRA_FILES:
        logging.shutdown()
        shutil.rmtree(out_dir, ignore_errors=True)


def generate_task(cfg: DictConfig) -> dict | None:
    return _task("generate", cfg)


def train_task(cfg: DictConfig) -> dict | None:
    return _task("train", cfg)


def evaluate_task(cfg: DictConfig) -> dict | None:
    return _task("evaluate", cfg)


TASKS = {"generate": generate_task, "train": train_task, "evaluate": evaluate_task}


def _hydra_message(text: str) -> str:
    """Condense Hydra's multi-line error report into one line."""
    import re

    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [m.group(1) for ln in lines if (m := re.search(r"\b\w*(?:Error|Exception): (.+)$", ln))]
    if errors:  # an exception Hydra reported with a traceback: keep its message
        return errors[-1]
    lines = [ln for ln in lines if not ln.startswith(("Set the environment variable HYDRA_FULL_ERROR",
                                                      "Traceback", "File ", "full_key:", "object_type="))]
    return " ".join(lines[:2]) if lines else "invalid command line"


_VALUE_OPTIONS = {"--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                  "--config-dir", "-cd", "--info", "-i", "--experimental-rerun", "--shell-completion", "-sc"}


def hydra_argv(args: list[str]) -> list[str]:
    """Options first, then overrides: Hydra's argparse rejects overrides on both sides of ``-m``."""
    options, overrides = [], []
    i = 0
    while i < len(args):
        a = args[i]
        if a.startswith("-"):
            options.append(a)
            nxt = args[i + 1] if i + 1 < len(args) else None
            if a in _VALUE_OPTIONS and nxt is not None and not nxt.startswith("-") and "=" not in nxt:
                options.append(nxt)
                i += 1
        else:
            overrides.append(a)
        i += 1
    return options + overrides


def run_stage(stage: str, args: list[str]) -> int:
    """Run a stage as a Hydra app with ``args`` as its command line; returns the exit status."""
    main = hydra.main(version_base="1.3", config_path="pkg://uuvgrukf.conf", config_name=stage)(TASKS[stage])
    argv, sys.argv = sys.argv, [f"uuvgrukf {stage}", *hydra_argv(args)]
    failures = None
    if "-m" in args or "--multirun" in args:
        failures = _mkstemp()
        os.environ[FAILURES_ENV] = failures
    captured = io.StringIO()
    code: int | str | None = 0
    try:
        with contextlib.redirect_stderr(captured):
            main()
    except StageFailed as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:
        code = exc.code
    finally:
        sys.argv = argv
        os.environ.pop(FAILURES_ENV, None)
    if code not in (0, None):
        print(f"error: {_hydra_message(captured.getvalue())}", file=sys.stderr)
        return 2
    sys.stderr.write(captured.getvalue())
    if failures is not None:
        return _report_failures(failures)
    return 0


def _mkstemp() -> str:
    import tempfile

    fd, path = tempfile.mkstemp(prefix="uuvgrukf-failures-", suffix=".jsonl")
    os.close(fd)
    return path


def _report_failures(path: str) -> int:
    try:
        lines = Path(path).read_text().splitlines()
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
    if not lines:
        return 0
    jobs = [json.loads(ln) for ln in lines]
    first = jobs[0]
    print(f"error: {len(jobs)} sweep job(s) failed; job {first['job']} ({' '.join(first['overrides'])}): "
          f"{first['error']}", file=sys.stderr)
    return 2

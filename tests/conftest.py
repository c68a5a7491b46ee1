"""Shared fixtures: small configs and a helper that runs the real CLI in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from uuvgrukf.config import Config

REPO = Path(__file__).resolve().parents[1]


def short_config(duration_s: float = 60.0, **groups) -> Config:
    """The default config cut to ``duration_s``; metrics start at min(100 s, duration / 2)."""
    cfg = Config()
    cfg = replace(cfg, scenario=replace(cfg.scenario, duration_s=duration_s),
                  metrics=replace(cfg.metrics, t0_s=min(cfg.metrics.t0_s, duration_s / 2)))
    return replace(cfg, **groups) if groups else cfg


def run_cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``uuvgrukf ARGS`` as a user runs it (a fresh process, the console script's entry point)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-c", "from uuvgrukf.cli import main; main()", *args],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env,
    )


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

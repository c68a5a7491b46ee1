"""``uuvgrukf report``: paper claims, estimator comparison, figures and sweeps (DESIGN §1, §10; MATH §10).

Input is evaluate output (DESIGN §8). One run directory (``summary.json`` in it) gives the single-run report;
a sweep directory (jobs below it, each with ``summary.json`` or a failed job's ``error.json``), or several
directories given together, give the sweep report. Output, built whole and renamed into place (:mod:`output`):
``report.md``, ``report.html`` (figures embedded), ``figures/*.png``, ``tables/*.csv``.

The modules, in the order a report is made: :mod:`load` (runs and sweep jobs), :mod:`claims` (MATH §10 claims
and their verdicts), :mod:`tables` (each table once, for CSV and Markdown), :mod:`figure_data` and
:mod:`figures` (what each figure shows; drawing it), :mod:`document` (formatting, Markdown, HTML),
:mod:`single_run` and :mod:`sweep` (the two reports).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from uuvgrukf.errors import UserError
from uuvgrukf.report.claims import CLAIMS
from uuvgrukf.report.load import discover
from uuvgrukf.report.single_run import report_run
from uuvgrukf.report.sweep import report_sweep

__all__ = ["CLAIMS", "run_report"]

log = logging.getLogger("uuvgrukf")


def run_report(dirs: Sequence[Path], out: Path | None = None) -> Path:
    """Report on evaluate output; returns the path of ``report.md``.

    One run directory: the full single-run report. A sweep directory, or several directories (each a run or
    a sweep, reported together as one sweep): the sweep report. Default output ``<first dir>/report``.
    """
    dirs = [Path(d) for d in dirs]
    if not dirs:
        raise UserError("report: give at least one run or sweep directory")
    jobs = discover(dirs)
    out = Path(out) if out is not None else dirs[0] / "report"
    single = len(dirs) == 1 and (dirs[0] / "summary.json").is_file()
    path = report_run(jobs[0], out) if single else report_sweep(jobs, out, dirs)
    log.info("report: wrote %s", path)
    return path

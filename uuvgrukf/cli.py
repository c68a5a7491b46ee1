"""The ``uuvgrukf`` command line: thin Typer commands over :mod:`uuvgrukf.tasks` and :mod:`uuvgrukf.api` (DESIGN §10).

``uuvgrukf --help`` imports neither Hydra nor torch nor pandas; each command imports its machinery only when it
runs. Trailing arguments of ``generate``, ``train`` and ``evaluate`` are Hydra overrides (``KEY=VALUE``), ``-m``
sweeps, ``--cfg job`` prints the composed config; the top-level help explains them once, in its epilog.
"""

from __future__ import annotations

import gc
import signal
import sys
from pathlib import Path
from typing import Annotated

import typer

OVERRIDES_HELP = (
    "generate, train and evaluate take Hydra overrides after the command: KEY=VALUE sets a config value "
    "(seed=3 scenario.duration_s=300), GROUP=OPTION picks a preset (channel=gilbert_elliott, experiment=paper), "
    "debug=tiny makes any stage take seconds. -m sweeps every combination of comma-separated values "
    "(evaluate -m channel.loss_rate=0,0.1,0.2; hydra/launcher=joblib runs the jobs in parallel), "
    "--cfg job prints the composed config instead of running.\n\n"
    "Bad input is one 'error: ...' line on stderr and exit status 2. "
    "From Python: uuvgrukf.api (generate, train, evaluate, report, load_run)."
)
STAGE = {
    "context_settings": {"allow_extra_args": True, "ignore_unknown_options": True},
    "options_metavar": "[-m] [--cfg job] [KEY=VALUE]...",
    "epilog": "KEY=VALUE overrides, -m and --cfg job: see uuvgrukf --help.",
}

app = typer.Typer(
    name="uuvgrukf",
    help="Multi-UUV formation under acoustic packet loss: generate -> train -> evaluate -> report.",
    epilog=OVERRIDES_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        from uuvgrukf import __version__

        print(f"uuvgrukf {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.", is_eager=True,
                                          callback=_print_version)] = False,
) -> None:
    pass


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, ``kill``, a batch scheduler's pre-emption) raised like Ctrl-C, so that a stage stops
    the same way: :func:`uuvgrukf.tasks.run` removes the run directory it created and the CLI says why."""


def _terminate(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the clean-up short
    raise Terminated()


def _interrupted(exc: KeyboardInterrupt) -> int:
    """Print the one line for an interrupt; the exit status a shell gives the signal (128 + its number)."""
    if isinstance(exc, Terminated):
        print("error: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    print("error: interrupted", file=sys.stderr)
    return 128 + signal.SIGINT


def _stage(stage: str, ctx: typer.Context) -> None:
    from uuvgrukf.tasks import run_stage

    try:
        code = run_stage(stage, list(ctx.args))
    except KeyboardInterrupt as exc:  # here, not in main(): Typer turns an interrupt into a silent exit 130
        code = _interrupted(exc)
    raise typer.Exit(code)


@app.command(**STAGE)
def generate(ctx: typer.Context) -> None:
    """Simulate leader manoeuvres (generate.families) to Parquet."""
    _stage("generate", ctx)


@app.command(**STAGE)
def train(ctx: typer.Context) -> None:
    """Train the GRU leader-state predictor (the paper's schedule)."""
    _stage("train", ctx)


@app.command(**STAGE)
def evaluate(ctx: typer.Context) -> None:
    """Fly the formation under packet loss with every estimator."""
    _stage("evaluate", ctx)


@app.command(no_args_is_help=True)
def report(
    dirs: Annotated[list[Path], typer.Argument(
        help="Evaluate run or sweep directories. One run directory: the full report (paper claims, estimator "
             "comparison, Figs. 8-11). A sweep directory, or several directories: one sweep report (the "
             "comparison per job and each metric against the swept parameter).",
        show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Report directory (default: <first directory>/report).", show_default=False)] = None,
) -> None:
    """Tables and figures (report.md, report.html) from evaluate runs."""
    from uuvgrukf.errors import UserError
    from uuvgrukf.report import run_report  # as api.report does

    try:
        path = run_report(dirs, out)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None
    print(path)


def main() -> None:
    """Console-script entry point. SIGTERM stops a run as Ctrl-C does (unless the caller ignores it).

    On the way out the garbage collector's objects are frozen: the interpreter's final collections otherwise walk
    every object torch, numba and pandas made (0.6-1.2 s of a default evaluate's exit); the process ends anyway,
    its outputs are written and closed, and atexit handlers still run."""
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        app()
    except KeyboardInterrupt as exc:  # outside a command (Typer's own handling covers the rest)
        sys.exit(_interrupted(exc))
    finally:
        gc.freeze()


if __name__ == "__main__":
    main()

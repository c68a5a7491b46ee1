"""The ``uuvgrukf`` command line: thin Typer commands over Hydra apps (DESIGN §10).

``uuvgrukf --help`` imports neither Hydra nor torch nor filterpy; each stage command imports its machinery
only when it runs. Trailing arguments of ``generate``, ``train`` and ``evaluate`` are Hydra overrides
(``KEY=VALUE``), ``-m`` sweeps, ``--cfg job`` prints the composed config.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

HYDRA_ARGS = {"allow_extra_args": True, "ignore_unknown_options": True}
OVERRIDES_HELP = (
    "Trailing arguments are Hydra overrides: KEY=VALUE (e.g. seed=3 scenario.duration_s=300), "
    "debug=tiny for a seconds-long run, -m to sweep (channel.loss_rate=0,0.1,0.2), "
    "hydra/launcher=joblib to run jobs in parallel, --cfg job to print the config."
)

app = typer.Typer(
    name="uuvgrukf",
    help="Multi-UUV formation under acoustic packet loss: generate -> train -> evaluate -> report.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _stage(stage: str, ctx: typer.Context) -> None:
    from uuvgrukf.tasks import run_stage

    raise typer.Exit(run_stage(stage, list(ctx.args)))


@app.command(context_settings=HYDRA_ARGS, help=f"Simulate leader spiral dives to Parquet. {OVERRIDES_HELP}")
def generate(ctx: typer.Context) -> None:
    _stage("generate", ctx)


@app.command(context_settings=HYDRA_ARGS,
             help=f"Train the GRU leader-state predictor with the paper's schedule. {OVERRIDES_HELP}")
def train(ctx: typer.Context) -> None:
    _stage("train", ctx)


@app.command(context_settings=HYDRA_ARGS,
             help=f"Run the formation under packet loss for every estimator (Monte Carlo). {OVERRIDES_HELP}")
def evaluate(ctx: typer.Context) -> None:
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
    """Write report.md, report.html, figures/*.png and tables/*.csv from evaluate results."""
    from uuvgrukf.errors import UserError
    from uuvgrukf.report import run_report

    try:
        path = run_report(dirs, out)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None
    print(path)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()

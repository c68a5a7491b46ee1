"""The sweep report: the comparison per job, each main metric against the swept parameter, the failed jobs; for a
sweep of the link (modem, formation spacing, delay compensation) where each estimator breaks (:mod:`link_sweep`); for
jobs on a shared medium (channel.mac) where relay pays (:mod:`medium_sweep`).

The swept keys are what the jobs recorded (``summary["sweep"]["keys"]``); jobs without a sweep record (plain
run directories given together) are compared by the keys whose values differ in their recorded overrides.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import yaml

from uuvgrukf import __version__
from uuvgrukf.report import claims as C
from uuvgrukf.report import figure_data, kinds, link_sweep, medium_sweep, output, tables
from uuvgrukf.report.document import Doc
from uuvgrukf.report.load import Failed, Job, Run, read_model_card
from uuvgrukf.report.single_run import out_of_distribution, rgru_text

DEFAULT_SWEEP_KEY = "channel.loss_rate"
KIND_KEYS = ("scenario", "scenario.kind")  # overrides that choose the scenario kind: the figures' panels


def _parse_override(text: str) -> tuple[str, str] | None:
    text = text.strip().lstrip("+~")
    if "=" not in text:
        return None
    key, value = text.split("=", 1)
    return None if key.startswith("hydra") else (key, value)


def overrides(job: Job) -> dict[str, str]:
    return dict(kv for kv in map(_parse_override, job.overrides) if kv)


def _parse(value: object) -> object:
    if not isinstance(value, str):
        return value
    try:
        return yaml.safe_load(value)
    except yaml.YAMLError:
        return value


def _config_value(config: dict, key: str) -> object:
    node: object = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def job_value(job: Job, key: str) -> object:
    """``key``'s value in ``job``: its sweep record, else its overrides, else (a run) its resolved config."""
    if isinstance(job, Run) and key in ((job.sweep or {}).get("values") or {}):
        return _parse(job.sweep["values"][key])
    if key in overrides(job):
        return _parse(overrides(job)[key])
    return _config_value(job.config, key) if isinstance(job, Run) else None


def _known_values(jobs: Sequence[Job], key: str) -> set[str]:
    """The distinct values of ``key`` over the runs, and the failed jobs that set it."""
    values = (job_value(j, key) for j in jobs if isinstance(j, Run) or key in overrides(j))
    return {yaml.safe_dump(v) for v in values}


def swept_keys(jobs: Sequence[Job]) -> tuple[list[str], str, str]:
    """(every swept key, the one for the x axis, a note on where they come from)."""
    recorded = [j.sweep for j in jobs if isinstance(j, Run) and j.sweep]
    if recorded:
        varying = list(dict.fromkeys(str(k) for r in recorded for k in r["keys"]))
        source = "the jobs' sweep records"
    else:  # separate runs given together: the keys their recorded overrides set differently
        keys = list(dict.fromkeys(k for j in jobs for k in overrides(j)))
        varying = [k for k in keys if len(_known_values(jobs, k)) > 1]
        source = "the runs' overrides"
    if not varying:
        return [], DEFAULT_SWEEP_KEY, f"no parameter varies between the jobs; x axis {DEFAULT_SWEEP_KEY}"
    if len(varying) == 1:
        return varying, varying[0], f"swept parameter {varying[0]} (from {source})"
    runs = [j for j in jobs if isinstance(j, Run)]
    numeric = [k for k in varying if figure_data.is_numeric([job_value(j, k) for j in runs])]
    key = numeric[0] if numeric else varying[0]
    return varying, key, (f"several parameters vary ({', '.join(varying)}, from {source}); x axis {key}, the "
                          f"first numeric one; the others give separate lines")


def _label(job: Job, root: Path | None) -> str:
    if root is not None:
        try:
            rel = job.path.resolve().relative_to(root)
            return str(rel) if str(rel) != "." else job.path.name
        except ValueError:
            pass
    return str(job.path)


def _common_root(jobs: Sequence[Job]) -> Path | None:
    try:
        root = Path(os.path.commonpath([str(j.path.resolve()) for j in jobs]))
    except ValueError:
        return None
    return root.parent if len(jobs) == 1 else root


def _meta(j: Run, params: list[str], root: Path | None) -> dict[str, object]:
    return {"job": _label(j, root), "path": str(j.path)} | {k: job_value(j, k) for k in params}


def _job_tables(runs: list[Run], params: list[str], root: Path | None
                ) -> tuple[list[tuple[str, tables.Table]], pd.DataFrame]:
    """The comparison of every job (one CSV, a Markdown table per column group) and the claims of every job
    that flies the paper's spiral (a frame; the claims are about it)."""
    comparisons, claim_frames = [], []
    for j in runs:
        meta = _meta(j, params, root)
        frame = tables.with_design(tables.comparison_frame(j.comparison()), j.predictor_design)
        comparisons.append(tables.with_columns(frame, {"kind": j.kind} | meta))
        if j.kind == "spiral":
            card, where = read_model_card(j)
            claim_frames.append(tables.with_columns(tables.claims_frame(C.claims(j, card, where)), meta))
    front = [("job", tables.text("job")), *((k, tables.text(k)) for k in params),
             ("estimator", tables.estimator_cell)]
    comparison = tables.grouped("comparison_by_job", pd.concat(comparisons, ignore_index=True), front)
    return comparison, pd.concat(claim_frames, ignore_index=True) if claim_frames else pd.DataFrame()


def _verdicts_table(claims: pd.DataFrame, params: list[str]) -> tables.Table:
    """Per job, how many claims agree, disagree, are not measured (Markdown only: the rows are in the CSV)."""
    counts = pd.crosstab(claims["job"], claims["verdict"]).reindex(columns=list(C.VERDICTS), fill_value=0)
    first = claims.drop_duplicates("job").set_index("job")[params]
    frame = first.join(counts).reset_index()
    return tables.Table(None, frame, [("job", tables.text("job")), *((k, tables.text(k)) for k in params),
                                      *((v, tables.text(v)) for v in C.VERDICTS)])


def report_sweep(jobs: list[Job], target: Path, dirs: Sequence[Path]) -> Path:
    """Write the sweep report of ``jobs`` (found in ``dirs``) into ``target``; returns the path of ``report.md``."""
    runs = [j for j in jobs if isinstance(j, Run)]
    failed = [j for j in jobs if isinstance(j, Failed)]
    varying, key, how = swept_keys(jobs)
    params = varying or [key]
    root = _common_root(jobs)

    def describe(j: Job) -> str:
        o = overrides(j)
        shown = [f"{k}={o[k]}" for k in varying if k in o] or [f"{k}={v}" for k, v in o.items()]
        return f"job {_label(j, root)} ({' '.join(shown)})" if shown else f"job {_label(j, root)}"

    comparison, claims = _job_tables(runs, params, root)
    frame = comparison[0][1].frame
    estimators = list(dict.fromkeys(e for r in runs for e in r.estimators))
    others = [k for k in varying if k != key and not (key not in KIND_KEYS and k in KIND_KEYS)]
    plots = figure_data.sweep_plots(frame, key, others, estimators, None if key in KIND_KEYS else "kind")
    title = f"uuvgrukf sweep report: {', '.join(str(d) for d in dirs)}"
    first = runs[0]
    with output.building(target, dirs) as outs:
        doc = Doc()
        out_of_distribution(doc, jobs)
        doc.h(1, title)
        doc.ul([
            f"{len(jobs)} job(s): {len(runs)} with results, {len(failed)} failed; {how}",
            f"estimators: {', '.join(estimators)}; episodes per job: "
            f"{', '.join(sorted({str(r.summary.get('episodes')) for r in runs}))}",
            f"plant: {', '.join(sorted({r.plant for r in runs}))}; simulation backend: "
            f"{', '.join(sorted({str(r.backend) for r in runs}))}",
            f"KF transition: {', '.join(sorted({str(r.summary.get('transition')) for r in runs}))}; GRU features: "
            f"{', '.join(sorted({str(r.summary.get('features')) for r in runs}))}; R_gru: "
            f"{rgru_text(read_model_card(first)[0], first.summary)} (first job)",
            f"report by uuvgrukf {__version__}; results by "
            f"{', '.join(sorted({str(r.summary.get('version')) for r in runs}))}",
        ])
        if failed:
            doc.h(2, "Failed jobs")
            doc.ul([f"{describe(j)} failed: {j.error}" for j in failed])
            outs.table(tables.Table("failed_jobs", pd.DataFrame(
                [{"job": _label(j, root), "path": str(j.path), "overrides": " ".join(j.overrides), "error": j.error}
                 for j in failed]), []))
        outs.table(comparison[0][1])
        if medium_sweep.applies(runs):  # a shared medium varies the MAC and relay too: its own section
            medium_sweep.write(doc, outs, [(_meta(r, params, root), r) for r in runs], job_value)
        elif link_sweep.varies_link(runs, job_value):  # the other varying keys tell its jobs apart
            link_others = [k for k in varying if k not in (*link_sweep.LINK_KEYS, *KIND_KEYS)]
            link_sweep.write(doc, outs, [(_meta(r, params, root), r) for r in runs], job_value, link_others)

        doc.h(2, f"Metrics against {key}")
        for plot in plots:
            doc.img(outs.figure(plot), plot.caption)
        doc.h(2, "Estimator comparison per job")
        for heading, table in comparison:
            doc.p(f"**{heading}**")
            doc.table(table)
        doc.p("Mean [95 % interval] over episodes of the worst follower, as in a single-run report; every column "
              "in `tables/comparison_by_job.csv`.")
        doc.h(2, "Per scenario kind")
        kinds.write(doc, outs, [(_meta(r, params, root), r) for r in runs], ["job", *params], 3)
        doc.h(2, "Paper claims per job")
        if claims.empty:
            doc.p("Not checked: no job flies the paper's spiral (the claims are about it).")
        else:
            outs.table(tables.Table("claims_by_job", claims, []))
            doc.table(_verdicts_table(claims, params))
            doc.p("Row by row in `tables/claims_by_job.csv`, for the jobs that fly the paper's spiral; a "
                  "single-run report on a job directory shows them in full.")
        doc.h(2, "Files")
        doc.ul([f"`{p}`" for p in sorted(outs.written)])
        outs.write_document(doc, title)
    return target / "report.md"

"""Stage ``report``: tables and figures from a real debug=tiny run and sweep, and bad input as one error line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import assert_user_error, run_cli
from matplotlib.image import imread

from uuvgrukf.analysis import metrics as mf
from uuvgrukf.errors import UserError
from uuvgrukf.report import CLAIMS, run_report

RUN_FIGURES = {
    "fig8_ideal_errors.png", "fig9_trajectories_2d.png", "fig10_trajectories_3d.png",
    "fig11_gru_vs_gru_kf_uuv2.png", "fig11_gru_vs_gru_kf_uuv3.png", "leader_estimate.png",
}
SWEEP_FIGURES = {
    "sweep_max_position_error_m.png", "sweep_position_rmse_m.png", "sweep_position_jitter_max_m.png",
    "sweep_settle_time_position_s.png",
}


def _ok(proc) -> None:
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """generate -> train -> evaluate (a run) and a 2-job joblib sweep, once for the module, via the CLI.

    The sweep leaves the GRU estimators out (its workers need neither the model nor torch), so it runs
    beside the generate -> train -> evaluate chain."""
    cwd = tmp_path_factory.mktemp("report")
    sweep = subprocess.Popen(
        [sys.executable, "-c", "from uuvgrukf.cli import main; main()", "evaluate", "-m", "debug=tiny",
         "channel.loss_rate=0.1,0.3", "evaluate.estimators=[ideal,kf]", "hydra/launcher=joblib",
         "hydra.sweep.dir=sweep"],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    try:
        for stage in ("generate", "train"):
            _ok(run_cli(stage, "debug=tiny", cwd=cwd))
        _ok(run_cli("evaluate", "debug=tiny", "hydra.run.dir=run", cwd=cwd))
        out, err = sweep.communicate(timeout=300)
    finally:
        if sweep.poll() is None:
            sweep.kill()
    assert sweep.returncode == 0, (out[-2000:], err[-3000:])
    for job in (0, 1):  # a parallel launcher runs each job with one thread (DESIGN §10)
        assert json.loads((cwd / f"sweep/{job}/summary.json").read_text())["threads"] == 1
    return cwd


@pytest.fixture(scope="module")
def run_report_dir(work) -> Path:
    proc = run_cli("report", "run", cwd=work)
    _ok(proc)
    assert proc.stdout.strip().endswith("report.md")
    return work / "run" / "report"


def assert_png_not_blank(path: Path) -> None:
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100, img.shape
    assert float(img.std()) > 0
    rgba = np.ascontiguousarray((img[..., :3] * 255).astype(np.uint8))
    packed = rgba[..., 0].astype(np.uint32) << 16 | rgba[..., 1].astype(np.uint32) << 8 | rgba[..., 2]
    assert np.unique(packed).size > 10  # more than a few flat colours


def worst_follower(metrics: pd.DataFrame, estimator: str, metric: str, quantities, combine=np.max):
    """Independent re-computation: per episode, combine the quantities per follower, max over followers."""
    sub = metrics[(metrics["estimator"] == estimator) & metrics["quantity"].isin(quantities)]
    per = sub.groupby(["episode", "vehicle"], observed=True)[metric].agg(lambda v: combine(v.to_numpy()))
    return per.groupby(level="episode").agg(lambda v: np.max(v.to_numpy())).to_numpy()  # NaN propagates


def test_run_report_writes_every_table_and_figure(run_report_dir):
    out = run_report_dir
    assert {p.name for p in (out / "figures").iterdir()} == RUN_FIGURES
    assert {p.name for p in (out / "tables").iterdir()} == {"claims.csv", "comparison.csv"}
    for png in (out / "figures").iterdir():
        assert_png_not_blank(png)
    md = (out / "report.md").read_text()
    for name in RUN_FIGURES:
        assert f"(figures/{name})" in md
    for needle in ("KF transition: `kinematic`", "GRU features: `increment`", "R_gru: diag(", "2 episodes",
                   "realised loss rate", "bernoulli, loss rate 0.1"):
        assert needle in md, needle
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(RUN_FIGURES)
    assert "src='figures/" not in html
    assert not list(out.rglob("*.tmp"))  # atomic writes leave nothing behind


def test_comparison_csv_matches_the_run_metrics(work, run_report_dir):
    metrics = pd.read_parquet(work / "run" / "metrics.parquet")
    summary = json.loads((work / "run" / "summary.json").read_text())
    table = pd.read_csv(run_report_dir / "tables" / "comparison.csv").set_index("estimator")
    assert list(table.index) == ["ideal", "hold", "kf", "gru", "gru_kf"]
    for est in table.index:
        want = worst_follower(metrics, est, "max_abs_after", ("x", "y", "z")).mean()
        assert table.loc[est, "max_position_error_m_mean"] == pytest.approx(want, rel=1e-12)
        rmse3 = worst_follower(metrics, est, "rmse", ("x", "y", "z"), lambda v: np.sqrt((v**2).sum())).mean()
        assert table.loc[est, "position_rmse_m_mean"] == pytest.approx(rmse3, rel=1e-12)
        jit = worst_follower(metrics, est, "jitter_max", ("x", "y", "z")).mean()
        assert table.loc[est, "position_jitter_max_m_mean"] == pytest.approx(jit, rel=1e-12)
        for metric in mf.FOLLOWER_METRICS:  # same reduction as evaluate's summary.json
            if summary["summary"][est][metric] is not None:  # None: ideal's loss rate (no link)
                assert table.loc[est, f"{metric}_mean"] == pytest.approx(summary["summary"][est][metric]["mean"])
    assert table["max_position_error_m_n"].eq(2).all()


def test_claims_csv_matches_the_run_metrics(work, run_report_dir):
    metrics = pd.read_parquet(work / "run" / "metrics.parquet")
    claims = pd.read_csv(run_report_dir / "tables" / "claims.csv", dtype={"row": str}).set_index("row")
    assert list(claims.index) == [c.row for c in CLAIMS] + ["19"]
    for c in CLAIMS:
        if c.relation == "paired":
            continue
        values = worst_follower(metrics, c.estimator, c.metric, c.quantities)
        row = claims.loc[c.row]
        assert row["mean"] == pytest.approx(np.nanmean(values), rel=1e-12, nan_ok=True), c.row
        assert row["worst_episode"] == pytest.approx(values.max(), rel=1e-12, nan_ok=True), c.row
        if c.relation == "<":
            assert row["verdict"] == ("agree" if values.max() < c.value else "disagree"), c.row
        elif c.relation == "≈" and np.isfinite(values).all():
            close = abs(values.mean() - c.value) <= 0.3 * c.value
            assert row["verdict"] == ("agree" if close else "disagree"), c.row
    # row 19 comes from the model card that `train debug=tiny` wrote (2 epochs, batch 8: not the paper's)
    assert "epochs 2" in claims.loc["19", "value"] and claims.loc["19", "verdict"] == "disagree"


def test_timeseries_errors_reproduce_the_metrics(work):
    """The figures read e_* from the timeseries: on the saved episode they give the metrics' settle times."""
    ts = pd.read_parquet(work / "run" / "timeseries.parquet")
    metrics = pd.read_parquet(work / "run" / "metrics.parquet")
    band = mf.bands(0.4, 0.02, 0.05, 0.01)
    for v in (1, 2):
        f = ts[(ts["estimator"] == "gru_kf") & (ts["vehicle"] == v) & (ts["episode"] == 0)]
        e = f[[f"e_{q}" for q in mf.QUANTITIES]].to_numpy()
        got = mf.settle_time(e, f["t"].to_numpy(), band)
        want = (metrics[(metrics["estimator"] == "gru_kf") & (metrics["vehicle"] == v) & (metrics["episode"] == 0)]
                .set_index("quantity").loc[list(mf.QUANTITIES), "settle_time_s"].to_numpy())
        np.testing.assert_allclose(got, want)


def test_sweep_report_plots_metrics_against_the_loss_rate_and_lists_failed_jobs(work, tmp_path):
    sweep = shutil.copytree(work / "sweep", tmp_path / "sweep")
    (sweep / "2").mkdir()  # a failed job as the evaluate task records it
    error = {"job": 2, "overrides": ["debug=tiny", "channel.loss_rate=1.5", "evaluate.estimators=[ideal,kf]"],
             "error": "channel.loss_rate must be in [0, 1], got 1.5"}
    (sweep / "2" / "error.json").write_text(json.dumps(error))
    proc = run_cli("report", str(sweep), cwd=tmp_path)
    _ok(proc)
    out = sweep / "report"
    assert {p.name for p in (out / "figures").iterdir()} == SWEEP_FIGURES
    for png in (out / "figures").iterdir():
        assert_png_not_blank(png)
    table = pd.read_csv(out / "tables" / "comparison_by_job.csv")
    assert sorted(table["channel.loss_rate"].unique()) == [0.1, 0.3]
    assert sorted(table["estimator"].unique()) == ["ideal", "kf"] and len(table) == 2 * 2
    md = (out / "report.md").read_text()
    assert "swept parameter channel.loss_rate" in md
    assert "job 2 (channel.loss_rate=1.5) failed: channel.loss_rate must be in [0, 1], got 1.5" in md
    failed = pd.read_csv(out / "tables" / "failed_jobs.csv")
    assert failed["job"].astype(str).tolist() == ["2"]
    assert (out / "report.html").read_text().count("data:image/png;base64,") == len(SWEEP_FIGURES)


def test_missing_estimators_are_not_measured_and_their_figures_skipped(work, tmp_path):
    run = tmp_path / "kf_only"
    run.mkdir()
    for name in ("summary.json", "config.yaml"):
        shutil.copy(work / "run" / name, run / name)
    for name in ("metrics.parquet", "timeseries.parquet"):
        frame = pd.read_parquet(work / "run" / name)
        frame[frame["estimator"] == "kf"].to_parquet(run / name, index=False)
    md = run_report([run], None).read_text()
    claims = pd.read_csv(run / "report" / "tables" / "claims.csv", dtype={"row": str}).set_index("row")
    assert (claims.loc[[c.row for c in CLAIMS], "verdict"] == "not measured").all()
    assert {p.name for p in (run / "report" / "figures").iterdir()} == {"leader_estimate.png"}
    assert "Figs. 8, 9 and 10: estimator ideal not in this run" in md and "Fig. 11: needs" in md


def test_a_run_without_timeseries_skips_the_figures(work, tmp_path):
    run = _copy_results(work, tmp_path / "no_timeseries")
    pd.DataFrame({c: [] for c in ("episode", "estimator", "vehicle", "t")}).to_parquet(run / "timeseries.parquet")
    md = run_report([run], tmp_path / "out").read_text()
    assert "Skipped: all figures: the run saved no timeseries" in md
    assert not list((tmp_path / "out" / "figures").iterdir())
    assert (tmp_path / "out" / "tables" / "claims.csv").is_file()


def _copy_results(work: Path, dest: Path) -> Path:
    dest.mkdir()
    for name in ("summary.json", "config.yaml", "metrics.parquet"):
        shutil.copy(work / "run" / name, dest / name)
    return dest


@pytest.mark.parametrize("case", ["empty", "unrelated", "column", "kind"])
def test_bad_input_via_the_cli_is_one_error_line(work, tmp_path, case):
    d = tmp_path / case
    if case == "empty":
        d.mkdir()
        needle = "no evaluate results"
    elif case == "unrelated":
        d.mkdir()
        (d / "notes.txt").write_text("hello\n")
        (d / "data.csv").write_text("a,b\n1,2\n")
        needle = "no summary.json below it"
    elif case == "column":
        _copy_results(work, d)
        frame = pd.read_parquet(d / "metrics.parquet").drop(columns=["jitter_rms"])
        frame.to_parquet(d / "metrics.parquet", index=False)
        needle = "missing column 'jitter_rms'"
    else:
        _copy_results(work, d)
        summary = json.loads((d / "summary.json").read_text()) | {"kind": "something-else"}
        (d / "summary.json").write_text(json.dumps(summary))
        needle = "not a uuvgrukf evaluate summary"
    assert_user_error(run_cli("report", str(d), cwd=tmp_path), needle)


def test_bad_input_in_process_raises_user_error(work, tmp_path):
    with pytest.raises(UserError, match="at least one"):
        run_report([], None)
    with pytest.raises(UserError, match="no such directory"):
        run_report([tmp_path / "nope"], None)
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="not a directory"):
        run_report([tmp_path / "file"], None)
    d = _copy_results(work, tmp_path / "schema")
    (d / "summary.json").write_text(json.dumps(json.loads((d / "summary.json").read_text()) | {"schema_version": 99}))
    with pytest.raises(UserError, match="schema version 99 is not supported"):
        run_report([d], None)
    (d / "summary.json").write_text("{not json")
    with pytest.raises(UserError, match="not a readable JSON"):
        run_report([d], None)
    d = _copy_results(work, tmp_path / "truncated")
    (d / "metrics.parquet").write_bytes((d / "metrics.parquet").read_bytes()[:200])
    with pytest.raises(UserError, match="not a readable Parquet"):
        run_report([d], None)

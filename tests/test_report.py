"""Stage ``report``: tables and figures from a real debug=tiny run and sweep, and bad input as one error line."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import assert_user_error, background, run_cli
from matplotlib.image import imread

from uuvgrukf.analysis import estimate
from uuvgrukf.analysis import metrics as mf
from uuvgrukf.errors import UserError
from uuvgrukf.report import CLAIMS, figure_data, manoeuvres, run_report
from uuvgrukf.report.figure_data import SWEEP_FIGURES as SWEEP_METRICS

RUN_FIGURES = {
    "fig8_ideal_errors.png", "fig9_trajectories_2d.png", "fig10_trajectories_3d.png",
    "fig11_gru_vs_gru_kf_uuv2.png", "fig11_gru_vs_gru_kf_uuv3.png", "leader_estimate.png",
    "estimate_by_age.png",  # the spiral never manoeuvres (no onset figure); nominal spiral: Fig. 9 shows the plan
    "aoi_distribution.png",  # the Link section's, for every channel kind (the link budget: channel=acoustic only)
}
SWEEP_FIGURES = {f"sweep_{name}.png" for name in SWEEP_METRICS} | {"estimate_by_age.png"}
RUN_TABLES = {"claims.csv", "comparison.csv", "by_kind.csv", "estimate_by_age.csv", "link.csv"}


def _ok(proc) -> None:
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])


WORK = background(
    __file__,
    ("evaluate", "-m", "debug=tiny", "channel.loss_rate=0.1,0.3", "evaluate.estimators=[ideal,kf]",
     "hydra/launcher=joblib", "hydra.sweep.dir=sweep"),
    ("generate", "debug=tiny"), ("train", "debug=tiny"), ("evaluate", "debug=tiny", "hydra.run.dir=run"),
    ("report", "run"),
)


@pytest.fixture(scope="module")
def work() -> Path:
    """generate -> train -> evaluate (a run) and its report, and a 2-job joblib sweep, once for the module, via the
    CLI's code path, made beside the tests (conftest.Background)."""
    cwd, procs = WORK.result()
    for job in (0, 1):  # a parallel launcher runs each job with one thread (DESIGN §10)
        assert json.loads((cwd / f"sweep/{job}/summary.json").read_text())["threads"] == 1
    # keys evaluate records (RunInfo, DESIGN §8), which the tests below read
    assert json.loads((cwd / "run" / "summary.json").read_text())["model_card"] == "data/models/gru.json"
    for job, rate in ((0, 0.1), (1, 0.3)):
        record = {"keys": ["channel.loss_rate"], "values": {"channel.loss_rate": rate}}
        assert json.loads((cwd / "sweep" / str(job) / "summary.json").read_text())["sweep"] == record
    assert procs[-1].stdout.strip().endswith("report.md")  # the run's report
    return cwd


def _patch_summary(run: Path, change) -> dict:
    path = run / "summary.json"
    summary = change(json.loads(path.read_text()))
    path.write_text(json.dumps(summary))
    return summary


@pytest.fixture(scope="module")
def run_report_dir(work) -> Path:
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
    assert {p.name for p in (out / "tables").iterdir()} == RUN_TABLES
    for png in (out / "figures").iterdir():
        assert_png_not_blank(png)
    md = (out / "report.md").read_text()
    for name in RUN_FIGURES:
        assert f"(figures/{name})" in md
    for needle in ("KF transition: `kinematic`", "GRU features: `increment`", "R_gru: diag(", "2 episodes",
                   "realised loss rate", "bernoulli, loss rate 0.1"):
        assert needle in md, needle
    html = (out / "report.html").read_text()
    assert html.count('<img src="data:image/png;base64,') == len(RUN_FIGURES)  # self-contained
    assert "figures/" not in html.split("<h2>Files</h2>")[0]
    # the link, claims, the comparison (formation, leader estimate, phases), paired differences, RMSE by packet age
    assert html.count("<table>") == 7 and "<th>estimator</th>" in html and "<td>gru_kf</td>" in html
    assert "<h2>Link</h2>" in html and "Acoustic link budget" not in html  # bernoulli: no link budget
    assert "<h2>Paper claims (MATH §10)</h2>" in html and "<strong>agree</strong>" in html
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("*.partial"))  # nothing half-written left
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(".report")]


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
        assert table.loc[est, "min_separation_m_mean"] == pytest.approx(  # as evaluate's per-quantity summary
            summary["summary"][est]["min_separation_m"]["mean"])
        if est != "ideal":
            assert table.loc[est, "realised_loss_rate_mean"] == pytest.approx(
                summary["summary"][est]["realised_loss_rate"]["mean"])
    assert table["max_position_error_m_n"].eq(2).all()
    # ideal never uses the link: no loss rate, in the CSV (empty), summary.json (null) and the document ("–")
    assert table.loc["ideal", [c for c in table.columns if c.startswith("realised_loss_rate")]].isna().all()
    assert summary["summary"]["ideal"]["realised_loss_rate"] is None
    assert summary["comparison"]["ideal"]["realised_loss_rate"] is None
    md = (run_report_dir / "report.md").read_text()
    lines = md.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("| estimator | max abs position error"))
    loss = [c.strip() for c in lines[at].split("|")].index("realised loss rate")

    def cell(estimator):  # the loss-rate cell of the estimator's row in the formation table (not the link table's)
        row = next(ln for ln in lines[at:] if ln.startswith(f"| {estimator} |"))
        return [c.strip() for c in row.split("|")][loss]

    assert cell("ideal") == "–" and cell("kf") != "–"
    assert f"**realised loss rate** {cell('kf')} (mean over followers" in md


def test_the_comparison_is_read_from_summary_json(work, run_report_dir, tmp_path):
    """report shows evaluate's recorded comparison; a summary without one gets the same reduction applied."""
    run = _copy_results(work, tmp_path / "recorded", timeseries=False)
    summary = _patch_summary(run, lambda s: s)
    summary["comparison"]["kf"]["max_position_error_m"] |= {"mean": 123.0, "ci95": [120.0, 126.0]}
    (run / "summary.json").write_text(json.dumps(summary))
    run_report([run], None)
    table = pd.read_csv(run / "report" / "tables" / "comparison.csv").set_index("estimator")
    assert table.loc["kf", ["max_position_error_m_mean", "max_position_error_m_ci_high"]].tolist() == [123.0, 126.0]
    assert "| kf | 123 [120, 126] |" in (run / "report" / "report.md").read_text()

    old = _copy_results(work, tmp_path / "older", timeseries=False)
    _patch_summary(old, lambda s: {k: v for k, v in s.items() if k != "comparison"})
    run_report([old], None)
    computed = pd.read_csv(old / "report" / "tables" / "comparison.csv")
    pd.testing.assert_frame_equal(computed, pd.read_csv(work / "run" / "report" / "tables" / "comparison.csv"))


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
    assert {p.name for p in (run / "report" / "figures").iterdir()} == {"leader_estimate.png", "estimate_by_age.png",
                                                                       "aoi_distribution.png"}
    link = pd.read_csv(run / "report" / "tables" / "link.csv")  # the run's estimators only, not the summary's all
    assert set(link["estimator"]) == {"kf"} and len(link) == 2
    assert "Figs. 8, 9 and 10: estimator ideal not in this run" in md and "Fig. 11: needs" in md


def test_a_run_without_timeseries_skips_the_figures(work, tmp_path):
    run = _copy_results(work, tmp_path / "no_timeseries")
    pd.DataFrame({c: [] for c in ("episode", "estimator", "vehicle", "t")}).to_parquet(run / "timeseries.parquet")
    md = run_report([run], tmp_path / "out").read_text()
    assert "Skipped: all figures: the run saved no timeseries" in md
    assert not list((tmp_path / "out" / "figures").iterdir())
    assert (tmp_path / "out" / "tables" / "claims.csv").is_file()


def _copy_results(work: Path, dest: Path, timeseries: bool | None = None) -> Path:
    """The run's results in ``dest``; ``timeseries``: None leaves it out, False saves none (no figures)."""
    dest.mkdir(parents=True)
    for name in ("summary.json", "config.yaml", "metrics.parquet") + (("timeseries.parquet",) if timeseries else ()):
        shutil.copy(work / "run" / name, dest / name)
    if timeseries is False:
        pd.DataFrame({c: [] for c in ("episode", "estimator", "vehicle", "t")}).to_parquet(dest / "timeseries.parquet")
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


def test_out_of_distribution_notes_are_a_warning_at_the_top(work, tmp_path):
    run = _copy_results(work, tmp_path / "ood", timeseries=False)
    notes = ["scenario.radius 200.0 m is outside the training range [20.0, 100.0] m",
             "scenario.yaw_rate 0.2 rad/s is outside the training range [0.02, 0.1] rad/s"]
    _patch_summary(run, lambda s: s | {"out_of_distribution": notes})
    md = run_report([run], None).read_text()
    top = md.split("\n# ")[0]  # everything before the title
    assert top.startswith("> **Warning: this run is out of the distribution the GRU was trained on**")
    assert all(f"> - {n}" in top for n in notes)
    html = (run / "report" / "report.html").read_text()
    assert html.index("<blockquote>") < html.index("<h1>")

    quiet = _copy_results(work, tmp_path / "in_range", timeseries=False)
    _patch_summary(quiet, lambda s: s | {"out_of_distribution": []})
    assert run_report([quiet], None).read_text().startswith("# uuvgrukf report")


def test_the_model_card_is_the_one_the_run_recorded(work, tmp_path):
    """No search: a card beside the run or in its parents is not used unless summary.json names it."""
    card = json.loads((work / "data" / "models" / "gru.json").read_text())
    run = _copy_results(work, tmp_path / "runs" / "a", timeseries=False)
    (tmp_path / "runs" / "gru.json").write_text(json.dumps(card))  # where the old report would have looked
    (run / "gru.json").write_text(json.dumps(card))

    def row19(model_card):
        _patch_summary(run, lambda s: s | {"model_card": model_card})
        run_report([run], None)
        claims = pd.read_csv(run / "report" / "tables" / "claims.csv", dtype={"row": str}).set_index("row")
        return claims.loc["19"]

    for missing, needle in ((None, "no model card recorded"), (str(tmp_path / "moved.json"), "is not available")):
        row = row19(missing)
        assert row["verdict"] == "not measured" and needle in row["note"], row.to_dict()
    other = dict(card, train=dict(card["train"], epochs=5, batch_size=16))  # the paper's schedule
    (tmp_path / "paper_card.json").write_text(json.dumps(other))
    row = row19(str(tmp_path / "paper_card.json"))
    assert row["verdict"] == "agree" and "epochs 5" in row["value"] and "paper_card.json" in row["metric"]


def _sweep_copy(work: Path, dest: Path, change) -> Path:
    sweep = shutil.copytree(work / "sweep", dest, ignore=shutil.ignore_patterns("report"))
    for job in (0, 1):
        _patch_summary(sweep / str(job), lambda s, j=job: change(j, s))
    return sweep


def test_the_swept_key_is_the_one_the_jobs_recorded(work, tmp_path):
    """The sweep record wins over what the overrides suggest (job 1 also sets the seed, outside the sweep)."""
    def change(job, s):
        return s | {"overrides": [*s["overrides"], "seed=5"]} if job == 1 else s

    sweep = _sweep_copy(work, tmp_path / "recorded", change)
    md = run_report([sweep], None).read_text()
    assert "swept parameter channel.loss_rate (from the jobs' sweep records)" in md
    table = pd.read_csv(sweep / "report" / "tables" / "comparison_by_job.csv")
    assert sorted(table["channel.loss_rate"].unique()) == [0.1, 0.3] and "seed" not in table.columns

    plain = _sweep_copy(work, tmp_path / "plain", lambda job, s: change(job, s) | {"sweep": None})
    md = run_report([plain], None).read_text()
    assert "several parameters vary (channel.loss_rate, seed, from the runs' overrides); x axis " \
           "channel.loss_rate" in md
    table = pd.read_csv(plain / "report" / "tables" / "comparison_by_job.csv")
    assert sorted(table["seed"].unique()) == [0, 5]


def test_plain_runs_given_together_are_compared_by_their_overrides(work, tmp_path):
    sweep = _sweep_copy(work, tmp_path / "runs", lambda job, s: s | {"sweep": None})
    proc = run_cli("report", str(sweep / "0"), str(sweep / "1"), "--out", str(tmp_path / "both"), cwd=tmp_path)
    _ok(proc)
    md = (tmp_path / "both" / "report.md").read_text()
    assert "swept parameter channel.loss_rate (from the runs' overrides)" in md
    assert {p.name for p in (tmp_path / "both" / "figures").iterdir()} == SWEEP_FIGURES


def test_an_unreadable_timeseries_leaves_no_report_behind(work, tmp_path):
    """Issue 8 item 2: one error line, exit 2, and neither a report directory nor a temporary one."""
    run = _copy_results(work, tmp_path / "truncated", timeseries=True)
    ts = run / "timeseries.parquet"
    ts.write_bytes(ts.read_bytes()[: ts.stat().st_size // 2])
    before = sorted(p.name for p in run.iterdir())
    assert_user_error(run_cli("report", str(run), cwd=tmp_path), "timeseries.parquet", "not a readable Parquet")
    assert sorted(p.name for p in run.iterdir()) == before  # no report/, no .report.*.partial


def test_a_failure_while_building_leaves_the_previous_report_untouched(work, run_report_dir, tmp_path, monkeypatch):
    """The previous report is the run's (copied: the same inputs); the build fails at its first figure, after
    the tables, half-way through writing it."""
    from uuvgrukf.report import figures

    run = _copy_results(work, tmp_path / "again", timeseries=True)
    shutil.copytree(run_report_dir, run / "report")
    first = run / "report" / "report.md"
    previous = {p.relative_to(run): p.read_bytes() for p in (run / "report").rglob("*") if p.is_file()}
    assert len(previous) > 10

    def broken(path, *args, **kwargs):
        path.write_bytes(b"half a figure")
        raise UserError("disk full (simulated)")

    monkeypatch.setattr(figures, "error_panels", broken)  # Fig. 8, the first figure drawn
    with pytest.raises(UserError, match="disk full"):
        run_report([run], None)
    assert {p.relative_to(run): p.read_bytes() for p in (run / "report").rglob("*") if p.is_file()} == previous
    assert sorted(p.name for p in run.iterdir() if p.name.startswith(".")) == []
    monkeypatch.undo()
    pd.DataFrame({c: [] for c in ("episode", "estimator", "vehicle", "t")}).to_parquet(run / "timeseries.parquet")
    assert run_report([run], None) == first  # a later report (now without figures) replaces the old one whole
    now = {p.relative_to(run) for p in (run / "report").rglob("*") if p.is_file()}
    figures = {p for p in previous if p.parts[1] == "figures"}
    assert figures and not figures & now
    assert sorted(p.name for p in run.iterdir() if p.name.startswith(".")) == []


def test_the_report_never_replaces_results_or_foreign_files(work, tmp_path):
    run = _copy_results(work, tmp_path / "precious", timeseries=False)
    with pytest.raises(UserError, match="would replace the results"):
        run_report([run], run)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("keep me\n")
    assert_user_error(run_cli("report", str(run), "--out", str(tmp_path / "notes"), cwd=tmp_path),
                      "not a report directory")
    assert (tmp_path / "notes" / "todo.txt").read_text() == "keep me\n"


KINDS = background(
    __file__,
    ("evaluate", "-m", "debug=tiny", "scenario=paper,lawnmower", "evaluate.leader=drawn", "scenario.duration_s=120",
     "scenario.lawnmower.leg_length_range=[40,60]", "channel.loss_rate=0.3", "evaluate.estimators=[ideal,hold,kf]",
     "evaluate.save_timeseries=2", "hydra.sweep.dir=sweep"),
    ("report", "sweep"),
)


@pytest.fixture(scope="module")
def kinds_sweep() -> Path:
    """A sweep over two scenario kinds with drawn plans (short lawnmower legs, so the leader turns in 120 s), and
    its report (conftest.Background)."""
    return KINDS.result()[0] / "sweep"


def test_a_sweep_over_kinds_reports_each_kind(kinds_sweep):
    out = kinds_sweep / "report"
    figures = {p.name for p in (out / "figures").iterdir()}
    per_kind = {"estimate_by_age_spiral.png", "leader_plans_spiral.png", "estimate_by_age_lawnmower.png",
                "manoeuvre_onsets_lawnmower.png", "leader_plans_lawnmower.png"}  # the spiral never manoeuvres
    assert figures == {f"sweep_{name}.png" for name in SWEEP_METRICS} | per_kind
    for png in (out / "figures").iterdir():
        assert_png_not_blank(png)
    md = (out / "report.md").read_text()
    for needle in ("### Scenario kind: spiral (leader: drawn)", "### Scenario kind: lawnmower (leader: drawn)",
                   "spiral: onset figure: no manoeuvre onset after t0", "swept parameter scenario"):
        assert needle in md, needle
    claims = pd.read_csv(out / "tables" / "claims_by_job.csv")
    assert claims["scenario"].unique().tolist() == ["paper"]  # the paper's claims are about its spiral
    by_kind = pd.read_csv(out / "tables" / "by_kind.csv")
    assert sorted(by_kind["kind"].unique()) == ["lawnmower", "spiral"] and len(by_kind) == 2 * 3
    for _, row in by_kind.iterrows():  # the table shows what each job recorded in summary.json
        summary = json.loads((kinds_sweep.parent / row["path"] / "summary.json").read_text())  # relative to cwd
        for name in ("max_position_error_m", "estimate_rmse_m", "estimate_before_packet_mean_m"):
            assert row[f"{name}_mean"] == pytest.approx(summary["comparison"][row["estimator"]][name]["mean"])
            if row["estimator"] == "kf":
                assert np.isnan(row[f"diff_{name}_mean"])
            else:
                want = summary["paired"]["differences"][row["estimator"]][name]
                assert row[f"diff_{name}_mean"] == pytest.approx(want["mean"])
                assert row[f"diff_{name}_ci_high"] == pytest.approx(want["ci95"][1])
    ages = pd.read_csv(out / "tables" / "estimate_by_age.csv")
    assert set(ages["estimator"]) == {"hold", "kf"}  # ideal never uses the link
    summary = json.loads((kinds_sweep / "1" / "summary.json").read_text())
    kf = ages[(ages["estimator"] == "kf") & (ages["kind"] == "lawnmower")].iloc[0]
    assert kf["age_4_8_steps"] == summary["estimate_by_age"]["estimators"]["kf"]["4_8"]["steps"] > 0


def test_a_run_of_another_kind_checks_no_paper_claim(kinds_sweep, tmp_path):
    md = run_report([kinds_sweep / "1"], tmp_path / "lawnmower").read_text()
    assert "Not checked: the paper's claims are about its spiral dive, and this run flies `lawnmower`." in md
    assert "scenario kind `lawnmower`, leader plans `drawn`" in md
    assert not (tmp_path / "lawnmower" / "tables" / "claims.csv").exists()
    assert {"manoeuvre_onsets.png", "leader_plans.png", "estimate_by_age.png"} <= {
        p.name for p in (tmp_path / "lawnmower" / "figures").iterdir()}


def _saved(T: int, changes: list[int], every: int) -> manoeuvres.Saved:
    """One episode, one follower, 1-s steps: d = k (the step), the follower's error 2 k, a packet every
    ``every`` steps, commanded-rate changes at ``changes``."""
    k = np.arange(T, dtype=float)
    change = np.zeros((1, T), bool)
    change[0, changes] = True
    received = (np.arange(T) % every == 0)[None, None]
    return manoeuvres.Saved(episodes=np.array([0]), t=k, leader=np.zeros((1, T, 3)), d=k[None, None],
                            pos=2 * k[None, None], received=received, aoi=estimate.packet_age(k, received),
                            change=change)


def test_the_onset_figure_averages_windows_around_each_change():
    tau, d, pos, n = manoeuvres.onset_windows(_saved(100, [5, 30, 60, 90], 4), t0=10.0)
    # 5 is before t0, 90 + 32 runs past the end: the onsets 30 and 60 remain; mean d at tau = (30 + 60) / 2 + tau
    assert n == 2 and tau[0] == manoeuvres.ONSET_WINDOW_S[0] and tau[-1] == manoeuvres.ONSET_WINDOW_S[1]
    np.testing.assert_allclose(d, 45.0 + tau)
    np.testing.assert_allclose(pos, 2 * (45.0 + tau))


def test_the_age_figure_takes_percentiles_per_age_bin():
    s = replace(_saved(400, [], 10), d=(np.arange(400) % 10).astype(float)[None, None])  # d = the packet age
    age, median, low, high = manoeuvres.age_curve(s, t0=0.0)
    np.testing.assert_allclose(age, np.arange(10) + 0.5)  # 40 steps per 1-s bin (>= MIN_SAMPLES)
    np.testing.assert_allclose(median, np.arange(10))
    np.testing.assert_allclose(low, np.arange(10)) and np.testing.assert_allclose(high, np.arange(10))


def test_sweep_figures_get_a_panel_per_kind():
    """A sweep of kinds x loss rates: the loss rate on the x axis, one panel per kind, a line per estimator."""
    rows = [{"kind": kind, "channel.loss_rate": rate, "estimator": est,
             **{f"{name}_{f}": 1.0 + rate for name in SWEEP_METRICS for f in ("mean", "ci_low", "ci_high")}}
            for kind in ("spiral", "lawnmower") for rate in (0.1, 0.3) for est in ("kf", "gru_kf")]
    plots = figure_data.sweep_plots(pd.DataFrame(rows), "channel.loss_rate", [], ["kf", "gru_kf"], "kind")
    assert [p.name for p in plots] == [f"sweep_{name}" for name in SWEEP_METRICS]
    panels = plots[0].args["panels"]
    assert [title for title, _ in panels] == ["kind spiral", "kind lawnmower"]
    assert [[ln[0] for ln in lines] for _, lines in panels] == [["kf", "gru_kf"]] * 2
    np.testing.assert_array_equal(panels[0][1][0][3], [0.1, 0.3])


def test_every_estimator_has_its_own_colour():
    from uuvgrukf.config import ESTIMATORS
    from uuvgrukf.report.figures import ESTIMATOR_COLORS

    assert set(ESTIMATORS) <= set(ESTIMATOR_COLORS)
    assert len(set(ESTIMATOR_COLORS.values())) == len(ESTIMATOR_COLORS)


def strict_loads(text: str) -> object:
    """RFC 8259 JSON, as jq and JavaScript read it: NaN, Infinity and -Infinity are errors."""
    def refuse(name: str) -> None:
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_summary_json_and_the_model_card_are_strict_json(work, run_report_dir):
    """A spiral never manoeuvres: its manoeuvre-phase statistics are NaN, written as null and read back as NaN
    (report and api.load_run), shown as "never"."""
    from uuvgrukf import api
    from uuvgrukf.report.load import load_run

    summary = strict_loads((work / "run" / "summary.json").read_text())
    strict_loads((work / "data" / "models" / "gru.json").read_text())
    entry = summary["comparison"]["kf"]["position_rmse_manoeuvre_m"]
    assert entry["mean"] is None and entry["ci95"] == [None, None] and entry["n"] == 0 and entry["n_nan"] == 2
    for run in (load_run(work / "run"), api.load_run(work / "run")):
        read = run.summary["comparison"]["kf"]["position_rmse_manoeuvre_m"]
        assert all(math.isnan(v) for v in (read["mean"], *read["ci95"], read["worst"])), read
        assert run.summary["model_card"] == summary["model_card"]  # other nulls and values as written
    table = pd.read_csv(run_report_dir / "tables" / "comparison.csv").set_index("estimator")
    assert np.isnan(table.loc["kf", "position_rmse_manoeuvre_m_mean"])
    assert table.loc["kf", "position_rmse_manoeuvre_m_n_nan"] == 2


def test_the_header_names_the_plant_and_the_backend(work, run_report_dir, tmp_path, monkeypatch):
    from uuvgrukf import api

    md = (run_report_dir / "report.md").read_text()
    assert "- plant: `fl`, feedback-linearised (MATH Eq. 6, the paper's); simulation backend `numba`" in md
    monkeypatch.chdir(tmp_path)  # in process, the command line's code path (uuvgrukf.api -> uuvgrukf.tasks.run)
    api.evaluate(["debug=tiny", "plant=hydro", "sim.backend=numpy", "evaluate.estimators=[ideal,kf]",
                  "scenario.duration_s=20", "metrics.t0_s=10",  # the header only: the numpy loop, kept short
                  "evaluate.save_timeseries=0", "evaluate.progress=false", f"hydra.run.dir={tmp_path / 'hydro'}"])
    md = run_report([tmp_path / "hydro"], None).read_text()
    header = md.split("\n## ")[0]
    assert "- plant: `hydro`, hydrodynamic, REMUS-100-class" in header, header
    assert "parameter mismatch ±0.2" in header and "simulation backend `numpy`" in header, header


RESIDUAL = background(
    __file__,
    ("generate", "debug=tiny"),
    ("train", "debug=tiny", "predictor=residual", "paths.model={cwd}/residual.pt", "hydra.run.dir={cwd}/train"),
    ("evaluate", "debug=tiny", "predictor=residual", "paths.model={cwd}/residual.pt", "evaluate.progress=false",
     "evaluate.estimators=[ideal,kf,gru,gru_kf]", "hydra.run.dir={cwd}/run"),
    ("report", "{cwd}/run"),
)


def test_a_residual_run_shows_its_design_and_scores_no_gru_claim():
    """predictor=residual: gru and gru_kf are kf plus a correction. Their paper claims are not measured; the
    report shows the gains the run used and the card's training, and names the design in the tables. (Trained,
    evaluated and reported through the command line's code path, beside the tests: conftest.Background.)"""
    root, _ = RESIDUAL.result()
    model = root / "residual.pt"
    card = strict_loads(model.with_suffix(".json").read_text())
    summary = strict_loads((root / "run" / "summary.json").read_text())
    out = root / "run" / "report"
    md = (out / "report.md").read_text()
    header = md.split("\n## ")[0]
    assert "R_gru: not known" not in header and "R_gru: none: the residual design" in header, header
    assert "(GRU design: residual, kf plus a learned correction; not the paper's GRU-only and GRU-KF)" in header
    assert "## Residual design (predictor=residual)" in md
    gains = pd.read_csv(out / "tables" / "residual_design.csv")
    assert gains["horizon_s"].tolist() == summary["horizons_s"] == card["horizons_s"]
    np.testing.assert_allclose(gains[[f"gain_{q}" for q in mf.QUANTITIES]].to_numpy(), summary["gains"], rtol=1e-12)
    np.testing.assert_allclose(gains["validation_rmse_gru_m"], card["validation_position_rmse_m"]["all"]["gru"])
    np.testing.assert_allclose(gains[[f"gain_{q}" for q in mf.QUANTITIES]].to_numpy(), card["gains_calibrated"],
                               rtol=1e-12)  # gru_kf's gain is the calibrated one (predictor.gain's default)
    np.testing.assert_allclose(gains["validation_rmse_gru_calibrated_m"],
                               card["validation_position_rmse_m"]["all"]["gru_calibrated"])
    assert f"Training (model card `{model.with_suffix('.json')}`): up to {card['train']['epochs']} epochs, adamw" in md
    assert f"the weights of epoch {card['kept_epoch']} kept" in md and "calibrated gain a_j" in md
    claims = pd.read_csv(out / "tables" / "claims.csv", dtype={"row": str}).set_index("row")
    gru_rows = [c.row for c in CLAIMS if {c.estimator, c.other} & {"gru", "gru_kf"}] + ["19"]
    assert (claims.loc[gru_rows, "verdict"] == "not measured").all()
    assert claims.loc[gru_rows, "note"].str.contains("predictor=residual: not the paper's GRU design").all()
    assert (claims.drop(index=gru_rows)["verdict"] != "not measured").all()  # the ideal rows are still scored
    table = pd.read_csv(out / "tables" / "comparison.csv").set_index("estimator")
    assert table["design"].fillna("").to_dict() == {"ideal": "", "kf": "", "gru": "residual", "gru_kf": "residual"}
    assert "| gru_kf (residual design) |" in md and "| kf |" in md

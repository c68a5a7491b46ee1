"""The link-sweep part of a sweep report (issue 18, ``make link``): the break rule on constructed statistics, and
the section on a real three-job sweep (debug=tiny, channel=s2c, spacing 10 / 200 m, delay compensation on / off)."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
from conftest import background

from uuvgrukf.report import link_sweep as ls
from uuvgrukf.report.load import Run, discover
from uuvgrukf.report.sweep import job_value

S2C_T_TX = 8 * 32 / 4800  # conf/channel/s2c.yaml: 32 B at 4800 bps, no header, preamble or processing [s]
SOUND_SPEED = 1500.0


def _stat(prefix: str, mean: float, lo: float, hi: float, n: int = 10) -> dict[str, object]:
    return {f"{prefix}_mean": mean, f"{prefix}_ci_low": lo, f"{prefix}_ci_high": hi, f"{prefix}_n": n,
            f"{prefix}_n_nan": 0, f"{prefix}_worst": hi}


def _row(estimator: str, spacing: float, rmse: tuple, error: tuple = (0.1, 0.1, 0.1), loss: tuple = (0, 0, 0),
         compensation: bool = True, modem: str = "s2c") -> dict[str, object]:
    return {"job": f"{estimator}-{spacing}", "kind": "yoyo", "leader": "drawn", "modem": modem, "variant": "",
            "spacing_m": spacing, "compensation": compensation, "estimator": estimator, "design": "",
            **_stat("estimate_rmse_m", *rmse), **_stat("max_position_error_m", *error),
            **_stat("realised_loss_rate", *loss), **_stat("aoi_mean_s", 2, 2, 2), **_stat("aoi_peak_s", 4, 4, 4)}


def _verdict(verdicts: pd.DataFrame, estimator: str) -> pd.Series:
    mine = verdicts[verdicts["estimator"] == estimator]
    assert len(mine) == 1, verdicts
    return mine.iloc[0]


def test_break_rule_on_constructed_statistics() -> None:
    frame = pd.DataFrame([
        # the estimate RMSE's whole interval above 0.1 L = 20 m at 200 m: breaks there
        _row("hold", 10, (0.5, 0.4, 0.6)), _row("hold", 200, (25, 21, 30)), _row("hold", 1000, (150, 120, 180)),
        # an interval that straddles the bound (20 m at 200 m, 100 m at 1000 m) is no break
        _row("kf", 10, (0.1, 0.1, 0.2)), _row("kf", 200, (22, 19, 25)), _row("kf", 1000, (90, 60, 101)),
        # the follower max error alone, at 1000 m (its lower end 101 m > 100 m)
        _row("gru_kf", 10, (0.1, 0.1, 0.2)), _row("gru_kf", 200, (0.3, 0.3, 0.5)),
        _row("gru_kf", 1000, (0.5, 0.45, 0.6), error=(105, 101, 110)),
        # the realised loss: breaks where its interval lies above 50 %
        _row("hybrid", 10, (0.1, 0.1, 0.2)), _row("hybrid", 200, (0.1, 0.1, 0.2), loss=(0.6, 0.52, 0.7)),
        _row("hybrid", 1000, (0.1, 0.1, 0.2), loss=(0.9, 0.8, 1.0)),
    ])
    verdicts = ls.breaks(frame)
    assert len(verdicts) == 4 and (verdicts["spacings_m"] == "10 200 1000").all()
    hold, kf, gru_kf, hybrid = (_verdict(verdicts, e) for e in ("hold", "kf", "gru_kf", "hybrid"))
    assert hold["breaks_at_m"] == 200 and "estimate RMSE" in hold["breaks_why"]
    assert "max error" not in hold["breaks_why"]
    assert math.isnan(kf["breaks_at_m"]) and kf["breaks_why"] == ""
    assert gru_kf["breaks_at_m"] == 1000 and gru_kf["breaks_why"].startswith("max error")
    assert hybrid["breaks_at_m"] == 200 and "realised loss" in hybrid["breaks_why"]
    # degrades: the RMSE's lower end above 2 x the upper end at 10 m; gru_kf: 0.3 < 2 x 0.2 at 200 m, 0.45 > 0.4
    assert hold["degrades_at_m"] == 200 and hold["degrade_ratio"] == pytest.approx(25 / 0.5)
    assert kf["degrades_at_m"] == 200 and kf["degrade_ratio"] == pytest.approx(220)
    assert gru_kf["degrades_at_m"] == 1000 and gru_kf["degrade_ratio"] == pytest.approx(5.0)
    assert math.isnan(hybrid["degrades_at_m"]) and math.isnan(hybrid["degrade_ratio"])
    # the constants are the rule: a looser bound moves the break
    assert ls.breaks(frame, fraction=0.02).set_index("estimator").loc["hold", "breaks_at_m"] == 10


def test_groups_duplicates_and_missing_statistics() -> None:
    no_stats = _row("kf", 200, (math.nan, math.nan, math.nan)) | {"estimate_rmse_m_n": pd.NA}
    frame = pd.DataFrame([
        _row("kf", 10, (0.1, 0.1, 0.2)), no_stats,
        _row("kf", 10, (0.1, 0.1, 0.2)) | {"job": "again"},  # the same setting from another sweep: dropped
        _row("kf", 10, (5, 4, 6), compensation=False), _row("kf", 200, (5.5, 4.5, 6.5), compensation=False),
        _row("kf", 10, (0.1, 0.1, 0.2), modem="micromodem_fsk"),
    ])
    assert len(ls.unique_rows(frame)) == 5
    verdicts = ls.breaks(frame)
    assert len(verdicts) == 3  # (s2c, on), (s2c, off), (fsk, on)
    on = verdicts[(verdicts["modem"] == "s2c") & verdicts["compensation"]].iloc[0]
    assert math.isnan(on["breaks_at_m"]) and math.isnan(on["degrades_at_m"])  # no statistic at 200 m: no verdict
    off = verdicts[(verdicts["modem"] == "s2c") & ~verdicts["compensation"]].iloc[0]
    assert off["breaks_at_m"] == 10 and math.isnan(off["degrades_at_m"])  # 4.5 < 2 x 6
    # jobs that differ in another swept key are kept apart, not taken for duplicates
    other = frame.assign(variant="channel.loss_rate=0.3", job="lossy")
    both = pd.concat([frame.assign(variant="channel.loss_rate=0.1"), other], ignore_index=True)
    assert len(ls.unique_rows(both)) == 10 and len(ls.breaks(both)) == 6


def _fake_run(kind: str, channel: dict) -> Run:
    return Run(Path(kind), {"scenario": {"kind": kind, "leader": "drawn"}}, pd.DataFrame(), {"channel": channel})


def test_which_sweeps_get_the_section() -> None:
    bern = [_fake_run("yoyo", {"kind": "bernoulli", "loss_rate": p}) for p in (0.1, 0.3)]
    acoustic = [_fake_run("yoyo", {"kind": "acoustic", "bitrate_bps": b}) for b in (80.0, 4800.0)]
    values = {id(bern[0]): {"channel": None, "formation.distance": 10.0, "kalman.delay_compensation": True},
              id(bern[1]): {"channel": None, "formation.distance": 10.0, "kalman.delay_compensation": True},
              id(acoustic[0]): {"channel": "micromodem_fsk", "formation.distance": 10.0,
                                "kalman.delay_compensation": True},
              id(acoustic[1]): {"channel": "s2c", "formation.distance": 10.0, "kalman.delay_compensation": True}}

    def value(run: Run, key: str) -> object:
        return values[id(run)][key]

    assert ls.modem_name(bern[0], value) == "bernoulli loss 0.1"
    assert ls.modem_name(acoustic[1], value) == "s2c"
    assert not ls.varies_link(bern, value)  # a loss-rate sweep is not a link sweep
    assert ls.varies_link(acoustic, value)  # two modems
    values[id(bern[1])]["formation.distance"] = 200.0
    assert ls.varies_link(bern, value)  # two spacings


BASE = ["debug=tiny", "channel=s2c", "scenario=yoyo", "evaluate.leader=drawn", "evaluate.estimators=[hold,kf]",
        "evaluate.progress=false"]
SWEEP = background(
    __file__,
    *(("evaluate", *BASE, *extra, f"hydra.run.dir={{cwd}}/runs/{name}")
      for name, extra in (("L10", ["formation.distance=10"]), ("L200", ["formation.distance=200"]),
                          ("L10_naive", ["formation.distance=10", "kalman.delay_compensation=false"]))),
    ("report", "{cwd}/runs", "--out", "{cwd}/report"),
)


@pytest.fixture(scope="module")
def sweep() -> tuple[Path, Path]:
    """Three tiny s2c runs on drawn yo-yo leaders (spacing 10 m with and without compensation, 200 m), reported
    together as one sweep; made beside the tests (conftest.Background)."""
    root = SWEEP.result()[0]
    return root / "runs", root / "report"


def test_link_section_on_a_real_sweep(sweep: tuple[Path, Path]) -> None:
    runs, report = sweep
    text = (report / "report.md").read_text()
    assert "## Where each estimator breaks on the link" in text and "**yoyo (leader: drawn), s2c**" in text
    assert (report / "figures" / "link_estimate_rmse_m_yoyo.png").is_file()
    frame = pd.read_csv(report / "tables" / "link_sweep.csv")
    assert len(frame) == 6 and set(frame["estimator"]) == {"hold", "kf"} and set(frame["modem"]) == {"s2c"}
    assert sorted(frame["spacing_m"].unique()) == [10.0, 200.0]
    # the decode delay is T_tx + d/c at the range at transmit time: its mean follows the mean range exactly
    assert ((frame["delay_mean_s"] - (S2C_T_TX + frame["range_mean_m"] / SOUND_SPEED)).abs() < 1e-9).all()
    assert (frame.loc[frame["spacing_m"] == 200, "delay_mean_s"] > 0.18).all()
    # the CSV's verdicts are the rule applied to the runs' statistics
    entries = [({"job": j.path.name}, j) for j in discover([runs])]
    recomputed = ls.breaks(ls.estimator_frame(entries, job_value))
    written = pd.read_csv(report / "tables" / "link_breaks.csv")
    pd.testing.assert_series_equal(written["breaks_at_m"], recomputed["breaks_at_m"].astype(float),
                                   check_names=False)
    # hold flies a stale packet (U x AoI, about 3 m): broken at the paper's 10 m by its estimate RMSE
    hold = recomputed[(recomputed["estimator"] == "hold") & recomputed["compensation"]].iloc[0]
    assert hold["breaks_at_m"] == 10 and "estimate RMSE" in hold["breaks_why"]
    kf = recomputed[recomputed["estimator"] == "kf"]
    assert not kf["breaks_why"].str.contains("estimate RMSE").any()
    # fusing at the stamp beats fusing as if measured at arrival (0.05-s time on the air, 10 m)
    at10 = frame[(frame["estimator"] == "kf") & (frame["spacing_m"] == 10)].set_index("compensation")
    assert at10.loc[True, "estimate_rmse_m_mean"] < at10.loc[False, "estimate_rmse_m_mean"]

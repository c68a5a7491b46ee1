"""``make replay``: a glider's recorded mission as the leader (issue 21), hold / kf / imm / gru_kf at 10 % and 30 %
Bernoulli loss.

Writes the glider's log (:mod:`glider_track`: a 0.4-m/s sawtooth between 10 m and 100 m, surfacing for GPS fixes,
dead-reckoned positions that jump at each fix, the glitches of a real log) to ``<out>/glider.csv``, replays it as
the leader (``scenario=replay``, lat/lon with headings in degrees, jumps over 1 m/s smoothed over the 2400 s before
them: the time back to the glider's previous fix), runs evaluate at each loss rate (``<out>/loss<p>/``) with the
residual GRU (``predictor=residual``, ``--model``; without it the run has hold, kf and imm only), builds each run's
report, and prints one table: per estimator and loss rate the leader-estimate RMSE and the followers' max position
error (mean [95 % interval] over episodes of the worst follower, as the report prints them) and the differences
against kf paired per episode, with what cleaning did and how far the cleaned replay lies from where the glider
really was (``glider_truth.csv``). The table also goes to ``<out>/replay.md``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import glider_track  # benchmarks/ is a folder of scripts, not a package

from uuvgrukf import api
from uuvgrukf.errors import UserError

ESTIMATORS = ("hold", "kf", "imm", "gru_kf")
LOSSES = (0.1, 0.3)
MAX_SPEED, JUMP_WINDOW = 1.0, 2400.0  # a glider's jumps: faster than 1 m/s, spread back to its previous fix
REPLAY = ["scenario=replay", "scenario.replay.latlon=true", "scenario.replay.angles=deg",
          f"scenario.replay.max_speed_mps={MAX_SPEED}", f"scenario.replay.jump_window_s={JUMP_WINDOW}"]


def replay_config(log: Path):
    """The ReplayConfig the runs' REPLAY overrides make."""
    from uuvgrukf.config.scenario import AngleUnit, ReplayConfig

    return ReplayConfig(path=str(log), latlon=True, angles=AngleUnit.deg, max_speed_mps=MAX_SPEED,
                        jump_window_s=JUMP_WINDOW)


def cell(entry: dict | None, digits: int = 3) -> str:
    if not entry or not entry.get("n"):
        return "n/a"
    lo, hi = entry["ci95"]
    return f"{entry['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def replay_error(log: Path, truth: Path) -> tuple[float, float]:
    """(max, RMS) horizontal distance [m] between the cleaned, smoothed replay and the glider's true track."""
    from uuvgrukf.sim.replay import fit_for, window_plan

    fit = fit_for(replay_config(log))
    t = np.arange(0.0, fit.track.duration_s - 0.05, 0.1)
    eta = window_plan(fit, 0.0, False).tabulate(t)[0]
    true = pd.read_csv(truth)
    d = np.hypot(eta[:, 0] - np.interp(t, true.t, true.x), eta[:, 1] - np.interp(t, true.t, true.y))
    return float(d.max()), float(np.sqrt((d * d).mean()))


def repair_text(e: dict) -> str:
    """One repair of the cleaning in a few words."""
    if "t_s" not in e:
        return f"{e['count']} {e['kind'].replace('_', ' ')} {e['action']}"
    size, unit = {"gap": (e.get("gap_s"), "s"), "jump": (e.get("jump_m"), "m")}.get(e["kind"], (e.get("offset_m"), "m"))
    return f"{e['kind']} {e['action']} at t = {e['t_s']:.0f} s ({size:.3g} {unit})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data/replay", help="directory of the track, the runs and the table")
    ap.add_argument("--model", default="data/estimators/gru.pt", help="the residual GRU (make estimators)")
    ap.add_argument("--episodes", type=int, default=20, help="loss realisations per run")
    ap.add_argument("--duration", type=float, default=3600.0, help="the mission's length [s]")
    ap.add_argument("--seed", type=int, default=0, help="the glider's log")
    ap.add_argument("--override", action="append", default=[], help="extra KEY=VALUE for every run (repeatable)")
    args = ap.parse_args()
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    start = time.perf_counter()
    log_path, truth_path = out / "glider.csv", out / "glider_truth.csv"
    log, truth = glider_track.simulate(args.duration, args.seed)
    log.to_csv(log_path, index=False)
    truth.to_csv(truth_path, index=False)
    names = list(ESTIMATORS if Path(args.model).is_file() else [e for e in ESTIMATORS if e != "gru_kf"])
    if "gru_kf" not in names:
        print(f"replay: no model at {args.model}: gru_kf left out (make estimators trains it)", flush=True)
    common = [*REPLAY, f"scenario.replay.path={log_path}", f"evaluate.episodes={args.episodes}",
              f"evaluate.estimators=[{','.join(names)}]", "evaluate.progress=false", "predictor=residual",
              f"paths.model={args.model}", *args.override]
    rows, ood, record = [], [], None
    for loss in LOSSES:
        t = time.perf_counter()
        try:
            run = api.evaluate([*common, f"channel.loss_rate={loss}"], run_dir=out / f"loss{round(100 * loss)}")
            api.report(run)
        except UserError as exc:
            print(f"error: loss {loss:g}: {exc}", file=sys.stderr)
            return 2
        summary = api.load_run(run).summary
        cmp, paired = summary["comparison"], summary["paired"]["differences"]
        ood, record = summary.get("out_of_distribution") or [], summary.get("replay") or record
        for est in names:
            diff = paired.get(est, {})
            rows.append([f"{100 * loss:g} %", est, cell(cmp[est]["estimate_rmse_m"]),
                         "–" if est == "kf" else cell(diff.get("estimate_rmse_m")),
                         cell(cmp[est]["max_position_error_m"]),
                         "–" if est == "kf" else cell(diff.get("max_position_error_m"))])
        print(f"replay: loss {loss:g} in {time.perf_counter() - t:.0f} s ({run})", flush=True)
    header = ["loss", "estimator", "leader-estimate RMSE [m]", "− kf (paired)", "follower max error [m]",
              "− kf (paired)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]
    from uuvgrukf.config.track import load_track

    track = load_track(replay_config(log_path))
    repairs = "; ".join(repair_text(e) for e in track.events)
    worst, rms = replay_error(log_path, truth_path)
    wall = time.perf_counter() - start
    text = (f"# A recorded leader: a glider's mission, {args.duration:g} s, {args.episodes} episodes per loss rate\n\n"
            f"Mean [95 % interval] over episodes of the worst follower; differences paired per episode against kf "
            f"(negative: better than kf). Cleaning: {repairs}. The cleaned, smoothed replay lies {rms:.2f} m (RMS; "
            f"max {worst:.2f} m) from where the glider really was; its raw dead-reckoned log up to "
            f"{max((e.get('jump_m', 0.0) for e in track.events), default=0.0):.0f} m (the largest fix jump).\n\n"
            + (f"Out of distribution for the GRU: {'; '.join(ood)}.\n\n" if ood else "")
            + "\n".join(lines) + f"\n\nWall time: {wall:.0f} s. Reports: {out}/loss10/report, {out}/loss30/report.\n")
    (out / "replay.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``make currents``: kf and gru_kf under the paper's current and under a Gauss-Markov current with a depth profile
(issue 23), on the paper's spiral and a yo-yo leader, at 10 % and 30 % Bernoulli loss.

One evaluate run per (scenario, loss rate, current), ``<out>/<scenario>_loss<p>_<current>/`` (``--out`` default
``data/currents``), ``--episodes`` episodes of ``--duration`` s each, estimators kf and gru_kf with the GRU
``--model`` (the paper's design; ``make currents`` trains it on the default dataset first). The two currents of a
(scenario, loss rate) pair see the same loss masks (the channel's stream does not depend on the current), so their
difference is paired per episode; under the Gauss-Markov current every episode draws its own current
(``conf/current/gauss_markov.yaml``) and every vehicle feels it at its own depth (``--profile``). Prints one table
(mean [95 % interval] over episodes of the worst follower, as summary.json's "comparison" records it, and the
paired difference Gauss-Markov - paper), what the GRU's card says is out of its distribution, and writes the table
to ``<out>/currents.md``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from uuvgrukf import api
from uuvgrukf.analysis import stats
from uuvgrukf.errors import UserError

SCENARIOS = ("paper", "yoyo")
LOSSES = (0.1, 0.3)
ESTIMATORS = ("kf", "gru_kf")
METRICS = (("estimate_rmse_m", "leader-estimate RMSE [m]"), ("max_position_error_m", "follower max error [m]"))
PROFILE = "[[10.0,1.0],[50.0,0.3]]"  # full speed above 10 m, 30 % below 50 m, linear between (CHOSEN)


def cell(entry: dict | stats.EpisodeStats | None, sign: bool = False) -> str:
    """mean [95 % interval], three significant digits (the paper's spiral is estimated to fractions of a mm)."""
    if entry is None:
        return "n/a"
    e = entry.to_dict() if isinstance(entry, stats.EpisodeStats) else entry
    if not e.get("n"):
        return "n/a"
    lo, hi = e["ci95"]
    f = "{:+.3g}" if sign else "{:.3g}"
    return f"{f.format(e['mean'])} [{f.format(lo)}, {f.format(hi)}]"


def per_episode(run: api.Run, est: str, metric: str) -> np.ndarray:
    """One value per episode (the worst follower), as summary.json's comparison reduces it."""
    c = stats.COLUMNS[metric]
    v = stats.episode_values(run.metrics, est, c.metric, c.quantities, c.over_quantities, c.over_followers)
    return v.sort_index().to_numpy(float)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data/currents", help="directory of the runs and the table")
    ap.add_argument("--model", default="data/currents/gru.pt", help="the paper design's GRU")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per run")
    ap.add_argument("--duration", type=float, default=600.0, help="scenario.duration_s of every run")
    ap.add_argument("--profile", default=PROFILE, help="current.profile of the Gauss-Markov runs")
    ap.add_argument("--plants", default="fl", help="comma-separated plants to run each case on (fl, hydro)")
    ap.add_argument("--override", action="append", default=[], help="extra KEY=VALUE for every run (repeatable)")
    args = ap.parse_args()
    if not Path(args.model).is_file():
        print(f"error: no model at {args.model}; make currents trains it (uuvgrukf generate && uuvgrukf train)",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    start = time.perf_counter()
    currents = {"paper": ["current=paper"], "gauss_markov": ["current=gauss_markov", f"current.profile={args.profile}"]}
    plants = args.plants.split(",")
    cases = [(plant, scenario, loss) for plant in plants for scenario in SCENARIOS for loss in LOSSES]
    runs: dict[tuple[str, str, float, str], api.Run] = {}
    for plant, scenario, loss in cases:
        for name, current in currents.items():
            run_dir = out / f"{plant}_{scenario}_loss{round(100 * loss)}_{name}"
            if run_dir.exists():
                shutil.rmtree(run_dir)
            t = time.perf_counter()
            try:
                path = api.evaluate([f"plant={plant}", f"scenario={scenario}", f"channel.loss_rate={loss}", *current,
                                     f"scenario.duration_s={args.duration}", f"evaluate.episodes={args.episodes}",
                                     f"evaluate.estimators=[{','.join(ESTIMATORS)}]", "evaluate.progress=false",
                                     f"paths.model={args.model}", *args.override], run_dir=run_dir)
            except UserError as exc:
                print(f"error: {plant}, {scenario}, loss {loss:g}, current {name}: {exc}", file=sys.stderr)
                return 2
            runs[plant, scenario, loss, name] = api.load_run(path)
            print(f"currents: plant {plant}, {scenario}, loss {loss:g}, current {name} in "
                  f"{time.perf_counter() - t:.0f} s", flush=True)
    header = ["plant", "scenario", "loss", "estimator"]
    for _, title in METRICS:
        header += [f"{title}, paper current", f"{title}, Gauss-Markov + profile", "GM − paper (paired)"]
    rows = []
    for plant, scenario, loss in cases:
        paper, gm = runs[plant, scenario, loss, "paper"], runs[plant, scenario, loss, "gauss_markov"]
        for est in ESTIMATORS:
            row = [plant, scenario, f"{100 * loss:g} %", est]
            for metric, _ in METRICS:
                diff = per_episode(gm, est, metric) - per_episode(paper, est, metric)
                row += [cell(paper.summary["comparison"][est][metric]), cell(gm.summary["comparison"][est][metric]),
                        cell(stats.episode_stats(diff, signed=True), sign=True)]
            rows.append(row)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]
    # what the leader felt and the GRU's coverage depend on neither the plant nor the loss rate: the first plant's
    first = [k for k in runs if k[0] == plants[0] and k[2] == LOSSES[0]]
    felt_lines = []
    for _, s, _, name in first:
        f = runs[plants[0], s, LOSSES[0], name].summary["current"]["at_leader"]
        felt_lines.append(f"- {s}, {name}: speed {f['speed_mps'][0]:.3f}-{f['speed_mps'][1]:.3f} m/s, down "
                          f"{f['down_mps'][0]:+.4f} to {f['down_mps'][1]:+.4f} m/s, direction swing up to "
                          f"{f['direction_swing_deg']:.1f} deg")
    ood = {f"{k[1]}, {k[3]}": runs[k].summary.get("out_of_distribution") or [] for k in first}
    card = json.loads(Path(args.model).with_suffix(".json").read_text())
    wall = time.perf_counter() - start
    text = (f"# Currents that change: {args.episodes} episodes x {args.duration:g} s per run\n\n"
            f"Mean [95 % interval] over episodes of the worst follower; GM − paper paired per episode (the same loss "
            f"masks). Gauss-Markov: conf/current/gauss_markov.yaml with current.profile={args.profile}. GRU: "
            f"{args.model} (trained on current model {(card.get('current') or {}).get('model', 'not recorded')}).\n\n"
            + "\n".join(lines) + "\n\nThe current at the leader (its plan's depth), every episode:\n\n"
            + "\n".join(felt_lines) + f"\n\nOut of the GRU's distribution (evaluate's lines, plant {plants[0]}, "
            f"{100 * LOSSES[0]:g} % loss):\n\n"
            + "\n".join(f"- {k}: {'; '.join(v) if v else 'none'}" for k, v in ood.items())
            + f"\n\nWall time: {wall:.0f} s.\n")
    (out / "currents.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``make learning-curve``: how much data the residual predictor needs (issue 20).

One mixed-family dataset (``--dataset``, written by ``uuvgrukf generate`` if missing) and one residual GRU per size
in ``--sizes``, each fitted on the first N train episodes (``train.episodes=N``) under the residual design's own
schedule (``train=residual``) and validated on the SAME validation episodes, so the sizes differ in their training
data alone. For each size, family and horizon: the validation RMSE of the 3-D position of the GRU's prediction
(kinematic + the predicted residual scaled by its calibrated gain: what gru_kf adds to the kf, as the card
records it) over the kinematic prediction's, and the training time.
Writes ``<out>/learning_curve.csv``, ``<out>/learning_curve.md`` (the table) and ``<out>/learning_curve.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from uuvgrukf import api
from uuvgrukf.errors import UserError

FAMILIES = ("paper", "lawnmower", "waypoints", "yoyo", "random")


def curve_rows(size: int, card: dict, wall_s: float) -> list[dict]:
    """One row per family (and ``all``) and horizon: GRU and kinematic validation RMSE [m] and their ratio."""
    val = card["validation_position_rmse_m"]
    rows = []
    for fam, entry in [("all", val["all"]), *sorted(val["per_family"].items())]:
        for h, gru, raw, kin in zip(card["horizons_s"], entry["gru_calibrated"], entry["gru"], entry["kinematic"],
                                    strict=True):
            rows.append({"episodes": size, "family": fam, "horizon_s": h, "gru_rmse_m": gru, "gru_raw_rmse_m": raw,
                         "kinematic_rmse_m": kin, "ratio": gru / kin if kin > 0 else float("nan"),
                         "epochs_run": card["epochs_run"], "best_epoch": card["best_epoch"],
                         "n_train_windows": card["n_train_windows"], "train_s": wall_s})
    return rows


def table(frame) -> str:
    """Markdown: per size and family, GRU / kinematic RMSE at each horizon; the training time and epochs."""
    horizons = sorted(frame.horizon_s.unique())
    head = ("| train episodes | windows | epochs (best) | train time [s] | family | "
            + " | ".join(f"GRU / kinematic at {h:g} s" for h in horizons) + " |")
    lines = [head, "|" + "---|" * (5 + len(horizons))]
    for (size, fam), g in frame.groupby(["episodes", "family"], sort=True):
        g = g.sort_values("horizon_s")
        first = g.iloc[0]
        cells = " | ".join(f"{r.ratio:.3f} ({r.gru_rmse_m:.3g} m)" for r in g.itertuples())
        lines.append(f"| {size} | {int(first.n_train_windows)} | {int(first.epochs_run)} ({int(first.best_epoch)}) | "
                     f"{first.train_s:.0f} | {fam} | {cells} |")
    return "\n".join(lines)


def figure(frame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizons = sorted(frame.horizon_s.unique())
    fig, axes = plt.subplots(1, len(horizons), figsize=(3.2 * len(horizons), 3.2), sharey=True)
    for ax, h in zip(axes, horizons, strict=True):
        for fam, g in frame[frame.horizon_s == h].groupby("family"):
            g = g.sort_values("episodes")
            ax.plot(g.episodes, g.ratio, marker="o", label=fam, lw=2.2 if fam == "all" else 1.2)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")  # the spiral (paper), which the kinematic model predicts exactly, sits far above 1
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        ax.set_title(f"horizon {h:g} s")
        ax.set_xlabel("train episodes")
    axes[0].set_ylabel("RMSE GRU / kinematic")
    axes[-1].legend(fontsize=7)
    fig.suptitle("Residual predictor learning curve (same validation episodes for every size)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data/learning_curve")
    ap.add_argument("--dataset", default=None, help="default: <out>/leader.parquet (generated if missing)")
    ap.add_argument("--sizes", default="32,64,128,256,512")
    ap.add_argument("--episodes", type=int, default=None,
                    help="episodes to generate (default: enough for the largest size's train split)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the sizes whose checkpoint and card are already in --out (their card's training time)")
    ap.add_argument("overrides", nargs="*", help="extra overrides for generate and train (e.g. predictor.hidden=64)")
    args = ap.parse_args(argv)
    import pandas as pd

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = sorted(int(s) for s in args.sizes.split(","))
    dataset = Path(args.dataset or out / "leader.parquet")
    common = [f"paths.dataset={dataset}", *args.overrides]
    try:
        if not dataset.exists():
            n = args.episodes or int(sizes[-1] / 0.7) + 8  # generate.splits' train share is 0.7
            api.generate([*common, f"generate.episodes={n}", f"generate.families=[{','.join(FAMILIES)}]",
                          f"hydra.run.dir={out}/logs/generate"])
        rows = []
        for size in sizes:
            model = out / f"residual_{size}.pt"
            if args.resume and model.exists() and model.with_suffix(".json").exists():
                card = json.loads(model.with_suffix(".json").read_text())
                wall = card["wall_time_s"]
            else:
                start = time.perf_counter()
                api.train([*common, "predictor=residual", f"train.episodes={size}", f"paths.model={model}",
                           f"hydra.run.dir={out}/logs/train_{size}"])
                wall = time.perf_counter() - start
                card = json.loads(model.with_suffix(".json").read_text())
            rows += curve_rows(size, card, wall)
            print(f"{size} episodes: {wall:.0f} s, {card['epochs_run']} epochs (best {card['best_epoch']})",
                  flush=True)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    frame = pd.DataFrame(rows)
    frame.to_csv(out / "learning_curve.csv", index=False)
    text = table(frame)
    (out / "learning_curve.md").write_text(text + "\n")
    figure(frame, out / "learning_curve.png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

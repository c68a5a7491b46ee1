"""``make estimators``' table: per scenario kind and link, kf's leader-estimate RMSE and every other estimator's paired
difference to it, from the ``summary.json`` of each evaluate run under the directories given.

Each cell of a difference is ``mean [95 % interval]`` of the per-episode paired difference estimator − kf as
evaluate records it (``summary.json`` "paired"), as a percentage of kf's mean RMSE; the last column is the
follower max error of kf / gru_kf / hybrid [m]. Usage: ``python benchmarks/estimators_table.py DIR... [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

KINDS = ["spiral", "lawnmower", "waypoints", "yoyo", "random", "replay"]
OTHERS = ("hold", "imm", "gru", "gru_kf", "hybrid")


def link_label(ch: dict) -> str:
    kind = {"bernoulli": "Bernoulli", "gilbert_elliott": f"GE burst {ch.get('mean_burst', 0):g}"}.get(
        ch["kind"], ch["kind"])
    text = f"{kind} {round(100 * ch['loss_rate'])} %"
    if ch.get("delay_s"):
        text += f", delay {ch['delay_s']:g} s"
    if ch.get("noise"):
        text += f", noise {ch['noise'][0]:g} m"
    return text


def row(summary: dict) -> tuple[tuple, dict] | None:
    """The sort key and cells of one run, or None without a kf row."""
    comparison, paired = summary["comparison"], summary.get("paired", {}).get("differences", {})
    if "kf" not in comparison:
        return None
    ch = summary["channel"]
    kf = comparison["kf"]["estimate_rmse_m"]
    model = (summary.get("sweep") or {}).get("values", {}).get("paths.model")
    label = link_label(ch) + (f" (model {Path(model).stem})" if model else "")
    cells = {"kind": summary["scenario"]["kind"], "link": label,
             "kf": f"{kf['mean']:.4f} [{kf['ci95'][0]:.4f}, {kf['ci95'][1]:.4f}]"}
    for est in OTHERS:
        d = paired.get(est, {}).get("estimate_rmse_m")
        if d is None:
            cells[est] = "–"
            continue
        m = kf["mean"]
        cells[est] = f"{100 * d['mean'] / m:+.0f} % [{100 * d['ci95'][0] / m:+.0f}, {100 * d['ci95'][1] / m:+.0f}]"
    cells["max"] = " / ".join(f"{comparison[e]['max_position_error_m']['mean']:.3f}" if e in comparison else "–"
                              for e in ("kf", "gru_kf", "hybrid"))
    kind = summary["scenario"]["kind"]
    key = (KINDS.index(kind) if kind in KINDS else len(KINDS), bool(ch.get("noise")), ch.get("delay_s") or 0.0,
           ch["kind"] != "bernoulli", ch["loss_rate"], model or "")
    return key, cells


def table(dirs: list[Path]) -> str:
    rows = []
    for d in dirs:
        for f in sorted(d.glob("**/summary.json")):
            got = row(json.loads(f.read_text()))
            if got is not None:
                rows.append(got)
    present = [e for e in OTHERS if any(c[e] != "–" for _, c in rows)]
    head = ["kind", "link", "kf estimate RMSE [m]", *(f"{e} − kf" for e in present),
            "follower max error kf / gru_kf / hybrid [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, c in sorted(rows, key=lambda r: r[0]):
        lines.append("| " + " | ".join([c["kind"], c["link"], c["kf"], *(c[e] for e in present), c["max"]]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    missing = [d for d in args.dirs if not d.is_dir()]
    if missing:
        print(f"error: no directory {missing[0]}", file=sys.stderr)
        return 2
    text = table(args.dirs)
    if args.out is not None:
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

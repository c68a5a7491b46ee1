"""What a GRU was trained on, and whether a scenario lies inside it (issue: silent failure out of range).

The ranges are those of the leader states the GRU was fitted on (training and validation episodes, every
step, start-up included): horizontal speed, the signed yaw rate psi_dot, the dive rate z_dot and the depth z.
``evaluate`` compares its scenario with them and warns when outside. Depth matters only for features that are
not translation-invariant (``absolute``); the ``increment`` features see only differences, so depth is not
compared for them.
"""

from __future__ import annotations

import numpy as np

from uuvgrukf.config import Config, Features

QUANTITIES = {  # name -> (unit, what it is)
    "speed": ("m/s", "horizontal speed U = R_t |r|"),
    "yaw_rate": ("rad/s", "yaw rate r (sign: turn direction)"),
    "dive_rate": ("m/s", "dive rate w_z"),
    "depth": ("m", "depth z"),
}
REL_MARGIN = 0.02  # a value within 2 % of the range's width (or of its value, for a single value) is inside


def training_ranges(states: np.ndarray) -> dict[str, list[float]]:
    """Ranges ``[low, high]`` over leader states X ``(n, 10)``."""
    X = np.asarray(states, float)
    values = {"speed": np.hypot(X[:, 5], X[:, 6]), "yaw_rate": X[:, 9], "dive_rate": X[:, 7], "depth": X[:, 2]}
    return {q: [float(v.min()), float(v.max())] for q, v in values.items()}


def scenario_values(cfg: Config) -> dict[str, list[float]]:
    """The paper's spiral's own ranges from its parameters (a single plan: degenerate ranges except depth); evaluate
    uses the ranges of the plans it flies instead (:func:`training_ranges` of the plan states), right for every
    kind and for drawn plans."""
    s = cfg.scenario
    z_end = s.start[2] + s.dive_rate * s.duration_s
    return {"speed": [s.radius * abs(s.yaw_rate)] * 2, "yaw_rate": [s.yaw_rate] * 2,
            "dive_rate": [s.dive_rate] * 2, "depth": [min(s.start[2], z_end), max(s.start[2], z_end)]}


def out_of_distribution(trained: dict[str, list[float]] | None, cfg: Config, features: Features,
                        values: dict[str, list[float]] | None = None) -> list[str]:
    """One line per scenario quantity outside the trained range (empty: inside, or nothing to compare).
    ``values``: the scenario's ranges (default :func:`scenario_values`, the spiral's parameters)."""
    if not trained:
        return ["the checkpoint records no training ranges; retrain with this version to have them checked"]
    compare = [q for q in QUANTITIES if q != "depth" or features is Features.absolute]
    out = []
    for q, (lo_s, hi_s) in (scenario_values(cfg) if values is None else values).items():
        if q not in compare or q not in trained:
            continue
        lo, hi = trained[q]
        margin = REL_MARGIN * max(hi - lo, abs(hi), abs(lo), 1e-12)
        if lo_s < lo - margin or hi_s > hi + margin:
            unit, what = QUANTITIES[q]
            shown = f"{lo_s:.4g}" if lo_s == hi_s else f"[{lo_s:.4g}, {hi_s:.4g}]"
            out.append(f"{what} = {shown} {unit} is outside the GRU's training range [{lo:.4g}, {hi:.4g}] {unit}")
    return out

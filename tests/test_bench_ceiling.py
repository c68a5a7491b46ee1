"""The ceiling loop of ``make bench`` (benchmarks/ceiling.py) flies what the package flies: its final states and
streamed errors equal the compiled rollout's with the ideal estimator, so the bench's ratios compare equal work."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO, short_config

from uuvgrukf.analysis.stream import after_mask, stream_spec
from uuvgrukf.config.groups import PlantKind
from uuvgrukf.estimators.registry import build_estimator
from uuvgrukf.kernels import channel
from uuvgrukf.sim.params import build_params, initial_state, nominal_episodes
from uuvgrukf.sim.rollout import RolloutInputs, rollout


@pytest.fixture(scope="module")
def ceiling():
    """benchmarks/ceiling.py as the module ``ceiling`` (the name bench.py imports it by: numba's cache of the
    loop records its module's name and imports it again when it loads)."""
    if "ceiling" not in sys.modules:
        spec = importlib.util.spec_from_file_location("ceiling", REPO / "benchmarks" / "ceiling.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["ceiling"] = module
        spec.loader.exec_module(module)
    return sys.modules["ceiling"]


def relative(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / np.abs(ref).max())


def test_ceiling_equals_the_compiled_rollout(ceiling):
    cfg = short_config(20.0)  # metrics from t0 = 10 s
    B, names = 2, ["ideal"]
    p = build_params(cfg, nominal_episodes(cfg, B))
    eta0, eta_dot0 = initial_state(cfg, p)
    T, F = p.n_steps, p.n_vehicles - 1
    broadcast = channel.broadcast_steps(T, cfg.scenario.dt, cfg.channel.broadcast_period_s)
    inputs = RolloutInputs(broadcast=broadcast, received=np.ones((B, T, F), bool))
    rec = rollout(p, build_estimator(cfg, names, B, None), eta0, eta_dot0, inputs, backend="numba",
                  stream=stream_spec(cfg, p, names, B))
    eta, eta_dot, sumsq, maxabs = ceiling.run(p, eta0, eta_dot0, True, cfg.metrics.t0_s)
    assert relative(eta, rec.eta[:, -1]) <= 1e-9
    assert relative(eta_dot, rec.eta_dot[:, -1]) <= 1e-9
    n_after = int(after_mask(T, p.dt, cfg.metrics.t0_s).sum())
    assert 0 < n_after < T
    assert relative(np.sqrt(sumsq / n_after), rec.metrics["rmse"]) <= 1e-9
    assert relative(maxabs, rec.metrics["max_abs_after"]) <= 1e-9
    # without the stream the trajectories are the same and nothing accumulates
    quiet = ceiling.run(p, eta0, eta_dot0, False, cfg.metrics.t0_s)
    np.testing.assert_array_equal(quiet[0], eta)
    assert not quiet[2].any()


def test_ceiling_refuses_what_it_leaves_out(ceiling):
    cfg = short_config(2.0)
    cfg = replace(cfg, plant=replace(cfg.plant, kind=PlantKind.hydro))
    p = build_params(cfg, nominal_episodes(cfg, 1))
    with pytest.raises(ValueError, match="plant=hydro"):
        ceiling.pack(p, *initial_state(cfg, p))

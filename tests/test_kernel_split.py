"""The compiled loop's split (issue 22): a configuration compiles only the plant and estimators it runs, and a
leader shared by the rows of one episode is the same bits as a leader simulated per row."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import background

from tests.test_backends import RECORDED, config
from uuvgrukf.config import ChannelConfig, LeaderMode, ScenarioKind
from uuvgrukf.sim import fast
from uuvgrukf.stages import evaluate

pytest.importorskip("numba")


def test_shared_leader_equals_the_leader_simulated_per_row(monkeypatch):
    """Three estimators x two episodes of drawn lawnmower legs: two leaders simulated, not six; every record,
    extra and metric equal bit for bit to one leader per row."""
    cfg = config(40.0, names=["ideal", "hold", "kf"], channel=ChannelConfig(loss_rate=0.3, noise=[0.5, 0.01, 0.05,
                                                                                                  0.005]))
    cfg = replace(cfg, scenario=replace(cfg.scenario, kind=ScenarioKind.lawnmower),
                  evaluate=replace(cfg.evaluate, leader=LeaderMode.drawn))
    groups = []
    original = fast.Prepared.leader_groups

    def counted(self):
        group, first = original(self)
        groups.append((self.B, first.size))
        return group, first

    monkeypatch.setattr(fast.Prepared, "leader_groups", counted)
    shared = evaluate.simulate(cfg, show_progress=False)[0]
    monkeypatch.setattr(fast, "SHARE_LEADER", False)
    per_row = evaluate.simulate(cfg, show_progress=False)[0]
    assert groups == [(6, 2), (6, 6)]  # the paper's nominal episodes would share one leader: the same inputs
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(shared, name), getattr(per_row, name), err_msg=name)
    assert set(shared.metrics) == set(per_row.metrics)
    for name, value in per_row.metrics.items():
        np.testing.assert_array_equal(shared.metrics[name], value, err_msg=name)


def test_leader_tables_cut_stretches_without_changing_a_bit(monkeypatch):
    """A leader-table budget of a few steps cuts the run into many stretches: the same numbers."""
    cfg = config(20.0, names=["hold", "kf"], episodes=1, channel=ChannelConfig(loss_rate=0.3))
    whole = evaluate.simulate(cfg, show_progress=False)[0]
    monkeypatch.setattr(fast, "LEAD_BYTES", 7 * 8 * 21)  # 7 steps per stretch for one group
    cut = evaluate.simulate(cfg, show_progress=False)[0]
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(cut, name), getattr(whole, name), err_msg=name)


PROBE = """
import json
from dataclasses import replace
from uuvgrukf.config import Config, EvaluateConfig
from uuvgrukf.sim import kernels_nb as K
from uuvgrukf.stages.evaluate import simulate
c = Config()
c = replace(c, scenario=replace(c.scenario, duration_s=2.0),
            evaluate=replace(EvaluateConfig(), estimators=["ideal", "hold", "kf"], episodes=1, progress=False))
simulate(c, show_progress=False)
print(json.dumps({n: len(getattr(K, n).signatures) for n in
                  ("imm_step", "log_likelihood", "advance", "thrust", "hydro_accel", "fl_advance", "kf_update")}))
"""


# its own empty cache: it never touches the checkout's, so it runs from the session's start, beside the warm-up
COMPILE = background(__file__, [sys.executable, "-c", PROBE], kind="argv", env={"NUMBA_CACHE_DIR": "{cwd}"},
                     at_start=True)


def test_a_configuration_compiles_only_the_plant_and_estimators_it_runs():
    """plant=fl without an IMM row, compiled from an empty cache in a fresh process (made beside the tests from
    the session's start: conftest.Background): the IMM's and the hydro plant's functions are never typed (numba
    compiles a callee when it types the call), while the FL plant and the Kalman update are."""
    (out,) = COMPILE.result()[1]
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    assert compiled["fl_advance"] >= 1 and compiled["kf_update"] >= 1, compiled
    for name in ("imm_step", "log_likelihood", "advance", "thrust", "hydro_accel"):
        assert compiled[name] == 0, (name, compiled)


def test_a_second_block_of_a_family_is_refused_not_overwritten():
    """The kernel holds one Kalman parameter set: two Kalman-family blocks with different Q run in numpy (the
    evaluate stage falls back, saying why) instead of the second's Q silently serving both."""
    from uuvgrukf.estimators.base import Stacked
    from uuvgrukf.estimators.registry import build_estimator

    cfg = config(10.0, names=["kf"], episodes=1)
    loose = replace(cfg, kalman=replace(cfg.kalman, q=[10 * v for v in cfg.kalman.q]))
    a = build_estimator(cfg, ["kf"], 1, None).blocks[0][0]
    b = build_estimator(loose, ["kf"], 1, None).blocks[0][0]
    assert fast.supports(Stacked([(a, np.arange(1))])) is None
    why = fast.supports(Stacked([(a, np.arange(1)), (b, np.arange(1, 2))]))
    assert why is not None and "two KalmanFamily blocks" in why


def test_rows_without_stops_on_their_own_thread_change_no_bit(monkeypatch):
    """GRU rows stop at every broadcast; hold and kf rows run each span on a pool thread meanwhile (two threads),
    or everything runs on one thread: the same numbers, and the same predictor calls."""
    from tests.test_backends import Extrapolating, gru_config
    from uuvgrukf import runtime

    cfg = gru_config(["hold", "kf", "gru", "gru_kf"], channel=ChannelConfig(loss_rate=0.4))
    runs = {}
    for threads in (2, 1):
        monkeypatch.setattr(runtime, "_threads", threads)
        predictor = Extrapolating()
        runs[threads] = evaluate.simulate(cfg, show_progress=False, predictor=predictor)[0], predictor.calls
    (two, two_calls), (one, one_calls) = runs[2], runs[1]
    assert len(two_calls) == len(one_calls) > 0
    for a, b in zip(two_calls, one_calls, strict=True):
        np.testing.assert_array_equal(a, b)
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
    for name, value in one.metrics.items():
        np.testing.assert_array_equal(two.metrics[name], value, err_msg=name)


def test_each_variant_has_a_cache_index_of_its_own():
    """numba's index is read, extended and written back by the process that compiles: two processes compiling two
    variants that shared one index could point one variant's key at the other's machine code."""
    from uuvgrukf.sim import kernels_nb as K

    paths = {K.kernel(fl, imm)._cache._cache_file._index_path for fl in (True, False) for imm in (True, False)}
    assert len(paths) == 4

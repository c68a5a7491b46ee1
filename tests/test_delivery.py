"""The delivery layer (uuvgrukf.sim.delivery): a packet fused at its stamp gives, at every step, exactly the estimate
of a follower that had the packets arrived by then at their broadcast instants; the naive fusion is the packet
fused as a broadcast at its arrival; a slot overtaken by a newer one is dropped."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import helix_leader, short_config

from uuvgrukf.config import ChannelConfig, EvaluateConfig, validate
from uuvgrukf.estimators.base import StepInputs, select
from uuvgrukf.estimators.registry import build_estimator
from uuvgrukf.sim.delivery import Fusion, arrival_steps, events
from uuvgrukf.sim.rollout import fused_slots

DT, T, PERIOD = 0.1, 260, 40
NAMES = ["ideal", "hold", "kf", "imm", "gru", "gru_kf"]


class Extrapolator:
    """A stand-in for the trained GRU: the last sample moved on by its own velocity over one period."""

    history_length = 3
    r_gru = np.array([0.25] * 3 + [1e-4] * 2 + [2.5e-3] * 3 + [4e-6] * 2)

    def __init__(self):
        self.calls = 0

    def predict(self, histories: np.ndarray) -> np.ndarray:
        self.calls += 1
        last = histories[:, -1].copy()
        last[:, :3] += PERIOD * DT * last[:, 5:8]
        return last


def setup(episodes: int = 3, loss: float = 0.3, seed: int = 0):
    cfg = short_config(T * DT, evaluate=replace(EvaluateConfig(), episodes=episodes, estimators=NAMES))
    cfg = replace(cfg, kalman=replace(cfg.kalman, max_coast_s=9.0))
    validate(cfg)
    est = build_estimator(cfg, NAMES, episodes, Extrapolator())
    B, F = len(NAMES) * episodes, 2
    t = np.arange(T) * DT
    leader = np.stack([helix_leader(t, wobble=0.3 * (b % 3)) for b in range(B)])  # (B, T, 10)
    broadcast = np.zeros(T, bool)
    broadcast[::PERIOD] = True
    rng = np.random.default_rng(seed)
    received = np.zeros((B, T, F), bool)
    received[:, broadcast] = rng.random((B, int(broadcast.sum()), F)) >= loss
    return est, leader, broadcast, received


def direct(est, leader, broadcast, received, upto: int, use: np.ndarray, at=None) -> np.ndarray:
    """The estimator's own loop to step ``upto``: slot m of follower f is a broadcast at its stamp where
    ``use[b, m, f]`` (at step ``at[b, m, f]`` instead, when given), and not a broadcast otherwise."""
    B, _, F = received.shape
    bsteps = np.flatnonzero(broadcast)
    where = np.broadcast_to(bsteps[None, :, None], use.shape) if at is None else at
    state = est.init(leader[:, 0], F)
    X = None
    for k in range(upto + 1):
        on = use & (where == k)  # (B, P, F): the slots fused at k
        hit = on.any(1)
        m = np.argmax(on, 1)
        packet = np.stack([leader[np.arange(B), bsteps[m[:, f]]] for f in range(F)], 1)
        rx = hit & np.take_along_axis(received, bsteps[m][:, None, :], 1)[:, 0]
        if hit.any():
            # a follower without a slot here sees it as received (so the GRU is not asked), and keeps its state
            new, Xn = est.step(state, StepInputs(k, leader[:, k], True, rx | ~hit, packet))
            old, Xo = est.step(state, StepInputs(k, leader[:, k], False, np.zeros((B, F), bool), np.zeros((B, F, 10))))
            state, X = select(est, hit, new, old), np.where(hit[..., None], Xn, Xo)
        else:
            state, X = est.step(state, StepInputs(k, leader[:, k], False, np.zeros((B, F), bool),
                                                  np.zeros((B, F, 10))))
    return X


def fused_run(est, leader, broadcast, received, arrival, compensate=True) -> np.ndarray:
    B, _, F = received.shape
    bsteps = np.flatnonzero(broadcast)
    fusion = Fusion(est, leader[:, 0], F, bsteps, received, None, arrival, compensate)
    index = np.cumsum(broadcast) - 1
    out = np.empty((B, T, F, 10))
    for k in range(T):
        out[:, k] = fusion.step(k, leader[:, k], int(index[k]) if broadcast[k] else None, int(index[k]))
    return out


@pytest.mark.parametrize("delay_s", [0.0, 0.5, 3.2, 5.5], ids=["none", "0.5s", "3.2s", "longer-than-a-period"])
@pytest.mark.kernel_free
def test_a_packet_fused_at_its_stamp_gives_the_estimate_of_the_packets_arrived_by_then(delay_s):
    """For every estimator (hold, kf, imm, gru, gru_kf, through losses and the coasting rule) the estimate at step
    k equals, bit for bit, the estimator's own loop in which exactly the slots arrived by k were broadcast at their
    stamps: the replay is the estimator's own arithmetic. A 5.5-s delay keeps a packet in flight at every broadcast
    (the replay from the state after the newest stamp)."""
    est, leader, broadcast, received = setup()
    B, _, F = received.shape
    bsteps = np.flatnonzero(broadcast)
    arrival = np.broadcast_to(arrival_steps(bsteps[None, :, None], delay_s, DT), (B, bsteps.size, F)).copy()
    got = fused_run(est, leader, broadcast, received, arrival)
    for k in (0, 5, 39, 40, 41, 45, 46, 75, 80, 120, 166, 199, 259):
        want = direct(est, leader, broadcast, received, k, arrival <= k)
        np.testing.assert_array_equal(got[:, k], want, err_msg=f"step {k}")


def test_the_naive_fusion_is_the_stamped_packet_fused_as_a_broadcast_at_its_arrival():
    est, leader, broadcast, received = setup(episodes=2)
    B, _, F = received.shape
    bsteps = np.flatnonzero(broadcast)
    arrival = np.broadcast_to(arrival_steps(bsteps[None, :, None], 3.2, DT), (B, bsteps.size, F)).copy()
    got = fused_run(est, leader, broadcast, received, arrival, compensate=False)
    for k in (31, 32, 33, 100, 259):
        want = direct(est, leader, broadcast, received, k, arrival <= k, at=arrival)
        np.testing.assert_array_equal(got[:, k], want, err_msg=f"step {k}")


def test_a_slot_overtaken_by_a_newer_one_is_dropped():
    """Slot 1 of follower 0 arrives after slot 2 (a constructed delay): at slot 2's arrival the follower fuses
    slot 2 and never slot 1; ``fused_slots`` says so, and the estimate is that of slots 0 and 2 only."""
    est, leader, broadcast, received = setup(episodes=1, loss=0.0)
    B, _, F = received.shape
    bsteps = np.flatnonzero(broadcast)
    arrival = np.broadcast_to(bsteps[None, :, None] + 2, (B, bsteps.size, F)).copy()
    arrival[:, 1, 0] = bsteps[2] + 10  # slot 1 (stamp 40) arrives at 90, after slot 2 (stamp 80) at 82
    fused = fused_slots(arrival, T)
    assert not fused[:, 1, 0].any() and fused[:, 1, 1].all() and fused[:, 2].all()
    ev, which = events(arrival, np.full((B, F), 1), 2, bsteps[2] + 2)
    assert ev[:, 0].all() and (which[:, 0] == 2).all()
    got = fused_run(est, leader, broadcast, received, arrival)
    k = bsteps[2] + 12
    np.testing.assert_array_equal(got[:, k], direct(est, leader, broadcast, received, k, fused & (arrival <= k)))


def test_arrival_rounds_up_to_the_control_step():
    assert arrival_steps(40, 0.0, 0.1) == 40
    assert arrival_steps(40, 0.5, 0.1) == 45  # 0.5 / 0.1 = 5.000000000000001 in floats: on the step
    assert arrival_steps(40, 0.5125, 0.1) == 46
    assert arrival_steps(40, 3.2 + 0.05 + 10 / 1500, 0.1) == 73


def test_a_negative_delay_or_one_on_the_acoustic_link_is_refused():
    from uuvgrukf.config import ChannelKind
    from uuvgrukf.errors import UserError

    for ch in (ChannelConfig(delay_s=-0.1), ChannelConfig(delay_s=float("inf")),
               ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.0, delay_s=0.5)):
        with pytest.raises(UserError, match=r"channel\.delay_s"):
            validate(replace(short_config(), channel=ch))


def test_a_3_2_s_delay_on_a_lawnmower_leader_costs_kf_little_with_compensation_and_metres_without():
    """The issue's bound: with 3.2 s from stamp to decode (an 80-bps modem's 32-byte frame), kf fusing at the stamp
    has at most 0.2x the leader-estimate RMSE of kf fusing as if the packet were current (measured: about 0.02x;
    the naive estimate lags by U x 3.2 s = 4.8 m)."""
    from uuvgrukf.config import ScenarioKind
    from uuvgrukf.stages import evaluate

    rmse = {}
    for comp in (True, False):
        cfg = short_config(400.0, channel=ChannelConfig(loss_rate=0.1, delay_s=3.2),
                           evaluate=replace(EvaluateConfig(), episodes=3, estimators=["kf"], progress=False))
        cfg = replace(cfg, scenario=replace(cfg.scenario, kind=ScenarioKind.lawnmower),
                      kalman=replace(cfg.kalman, delay_compensation=comp))
        validate(cfg)
        rmse[comp] = evaluate.simulate(cfg, show_progress=False)[0].metrics["estimate_rmse_m"]
    assert rmse[False].min() > 3.0, rmse[False]  # the lag U x D, about 4.8 m
    assert rmse[True].mean() <= 0.2 * rmse[False].mean(), (rmse[True], rmse[False])

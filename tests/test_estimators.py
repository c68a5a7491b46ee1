"""The five leader-state estimators on the lossy link (DESIGN §4, §5; MATH §4.3-§5, §7).

The GRU estimators are driven by test-only predictors (the ``LeaderPredictor`` protocol), never a trained GRU:
one that returns the true leader state at the next broadcast (optionally biased), one that extrapolates.
The leader's motion does not depend on the estimator, so an ideal rollout gives the truth they look up.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.analysis.metrics import errors
from uuvgrukf.config import (
    ChannelConfig,
    ChannelKind,
    Config,
    EvaluateConfig,
    KalmanConfig,
    KFBackendKind,
    validate,
)
from uuvgrukf.estimators.base import StepInputs
from uuvgrukf.estimators.registry import build_estimator, r_true
from uuvgrukf.estimators.strategies import KalmanFamily
from uuvgrukf.kernels import kalman
from uuvgrukf.sim.rollout import Record
from uuvgrukf.stages import evaluate
from uuvgrukf.state import expand_groups

DURATION = 200.0  # s: 51 broadcasts (t = 0, 4, ..., 200), 100 s of metrics after t0 = 100 s
R_GRU = expand_groups(KalmanConfig().r_gru_floor)  # the floored R_gru of MATH §7
OFFSET = np.array([10.0, 10.0, 0, 0, 0, 0, 0, 0, 0, 0])  # a bad prediction: 10 m off on x and y
ALL = ("ideal", "hold", "kf", "gru", "gru_kf")
DELTA = expand_groups([1.0, 0.05, 0.1, 0.01])  # a packet far from the prior, per component


def config(duration: float = DURATION, names: tuple[str, ...] = ("ideal",), episodes: int = 1, **channel) -> Config:
    cfg = short_config(
        duration,
        channel=replace(ChannelConfig(), **channel),
        evaluate=replace(EvaluateConfig(), episodes=episodes, estimators=list(names), progress=False),
    )
    validate(cfg)
    return cfg


@dataclass(frozen=True)
class Run:
    """One ``evaluate.simulate`` result with per-estimator views (row ``s * E + e``)."""

    rec: Record
    names: list[str]
    E: int

    def rows(self, name: str) -> slice:
        s = self.names.index(name)
        return slice(s * self.E, (s + 1) * self.E)

    @property
    def leader(self) -> np.ndarray:  # (B, T, 10) true leader state
        return np.concatenate([self.rec.eta[:, :, 0], self.rec.eta_dot[:, :, 0]], -1)

    def hat_error(self, name: str) -> np.ndarray:  # (E, T, F, 10) estimate - truth
        r = self.rows(name)
        return self.rec.hat[r] - self.leader[r][:, :, None]

    def position_error(self, name: str) -> np.ndarray:  # (E, T, F, 3) follower error vs desired (true leader)
        r, rec = self.rows(name), self.rec
        return errors(rec.eta[r], rec.eta_dot[r], rec.eta_d[r], rec.eta_dot_d[r])[:, :, 1:, :3]

    def late(self, cfg: Config) -> np.ndarray:
        return self.rec.t >= cfg.metrics.t0_s

    def lost_ready(self, L: int) -> np.ndarray:
        """(E, T, F) lost broadcasts at which the history already holds ``L`` samples (the GRU rule fires)."""
        bc = self.rec.broadcast
        packet = np.cumsum(bc) - 1
        return bc[None, :, None] & (packet >= L)[None, :, None] & ~self.rec.received[: self.E]


def simulate(cfg: Config, predictor=None) -> Run:
    """``evaluate.simulate`` with a test-only predictor in place of the trained GRU."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(evaluate, "load_predictor_for", lambda _cfg: predictor)
        rec, names, E = evaluate.simulate(cfg, show_progress=False)
    return Run(rec, names, E)


class SpyPredictor:
    """Base of the test-only predictors: records every call and refuses a history that is not full."""

    def __init__(self, history_length: int = 3) -> None:
        self.history_length = history_length
        self.r_gru = R_GRU.copy()
        self.calls: list[np.ndarray] = []

    def predict(self, histories: np.ndarray) -> np.ndarray:
        assert histories.ndim == 3 and histories.shape[1:] == (self.history_length, 10), histories.shape
        assert not np.all(histories == 0.0, axis=-1).any(), "an unfilled (zero) history slot reached the GRU"
        self.calls.append(histories.copy())
        out = self._predict(histories)
        assert out.shape == (histories.shape[0], 10)
        return out

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class TruthPredictor(SpyPredictor):
    """The true leader state at the next broadcast, plus ``offset``.

    The history's last sample is matched to the recorded leader path at the broadcast instants on depth and
    yaw (0.4 m and 0.12 rad apart between broadcasts; neither is offset, and the estimators keep them close).
    """

    def __init__(self, leader_bc: np.ndarray, offset: np.ndarray | float = 0.0, history_length: int = 3):
        super().__init__(history_length)
        self.leader_bc, self.offset = leader_bc, offset

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        last = histories[:, -1]
        dist = (np.abs(last[:, None, 2] - self.leader_bc[None, :, 2]) / 0.4
                + np.abs(last[:, None, 4] - self.leader_bc[None, :, 4]) / 0.12)
        m = dist.argmin(1)
        assert dist[np.arange(m.size), m].max() < 0.5, "ambiguous match to the leader path"
        return self.leader_bc[m + 1] + self.offset


class ExtrapolatingPredictor(SpyPredictor):
    """Linear extrapolation of the last two samples (cheap, deterministic, roughly right)."""

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        return 2.0 * histories[:, -1] - histories[:, -2]


class ShiftPredictor(SpyPredictor):
    """The last sample shifted by ``OFFSET``: an output easy to recognise."""

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        return histories[:, -1] + OFFSET


# ---------------------------------------------------------------------------------------------------------
# module fixtures: one rollout each, shared by the tests below


@pytest.fixture(scope="module")
def leader_path() -> tuple[np.ndarray, np.ndarray]:
    """True leader state (T, 10) and broadcast mask (T,) of the scenario, from an ideal rollout."""
    run = simulate(config())
    return run.leader[0], run.rec.broadcast


@pytest.fixture(scope="module")
def lossless() -> tuple[Config, Run, SpyPredictor]:
    cfg = config(names=ALL, episodes=2, kind=ChannelKind.none)
    predictor = ShiftPredictor()  # must never be called: nothing is lost
    return cfg, simulate(cfg, predictor), predictor


def oracle_run(leader_path, offset) -> tuple[Config, Run, TruthPredictor]:
    X, bc = leader_path
    cfg = config(names=ALL, episodes=3, loss_rate=0.2)
    predictor = TruthPredictor(X[bc], offset=offset)
    run = simulate(cfg, predictor)
    np.testing.assert_array_equal(run.leader, np.broadcast_to(X, run.leader.shape))  # leader ignores estimators
    return cfg, run, predictor


@pytest.fixture(scope="module")
def truth_run(leader_path) -> tuple[Config, Run, TruthPredictor]:
    return oracle_run(leader_path, 0.0)


@pytest.fixture(scope="module")
def biased_run(leader_path) -> tuple[Config, Run, TruthPredictor]:
    return oracle_run(leader_path, OFFSET)


# ---------------------------------------------------------------------------------------------------------
# a lossless link: the Kalman family tracks like ideal, hold is a saw-tooth


def test_lossless_kalman_family_tracks_like_ideal(lossless):
    cfg, run, predictor = lossless
    late = run.late(cfg)
    ideal_err = run.position_error("ideal")
    assert np.linalg.norm(ideal_err[:, late], axis=-1).max() < 0.02  # the reference is itself tight
    for name in ("kf", "gru", "gru_kf"):
        diff = np.linalg.norm(run.position_error(name) - ideal_err, axis=-1)
        assert diff[:, late].max() < 0.01, (name, diff[:, late].max())
        assert np.linalg.norm(run.hat_error(name)[:, late, :, :3], axis=-1).max() < 0.005, name
    np.testing.assert_array_equal(run.rec.hat[run.rows("gru")], run.rec.hat[run.rows("kf")])
    np.testing.assert_array_equal(run.rec.hat[run.rows("gru_kf")], run.rec.hat[run.rows("kf")])
    assert predictor.calls == []


def test_lossless_hold_is_a_four_second_saw_tooth(lossless):
    cfg, run, _ = lossless
    err = np.linalg.norm(run.hat_error("hold")[..., :3], axis=-1)  # (E, T, F)
    bc = np.flatnonzero(run.rec.broadcast)
    period = bc[1] - bc[0]
    assert period * cfg.scenario.dt == pytest.approx(4.0)
    np.testing.assert_array_equal(err[:, bc], 0.0)  # each broadcast replaces the held state exactly
    U = np.hypot(cfg.scenario.radius * cfg.scenario.yaw_rate, cfg.scenario.dive_rate)  # leader speed, 1.503 m/s
    before = err[:, bc[1:] - 1]  # the last step before the next broadcast: held for 3.9 s
    np.testing.assert_allclose(before, U * (period - 1) * cfg.scenario.dt, rtol=0.01)
    for k0 in bc[:-1]:  # grows monotonically between broadcasts
        assert (np.diff(err[:, k0 : k0 + period], axis=1) > 0).all()
    late = run.late(cfg)
    assert np.linalg.norm(run.position_error("hold")[:, late], axis=-1).max() > 1.0  # and the follower feels it


# ---------------------------------------------------------------------------------------------------------
# a lossy link with a predictor that knows the truth (or the truth + 10 m)


def test_hold_keeps_the_last_received_packet_through_losses(truth_run):
    _, run, _ = truth_run
    rows, T = run.rows("hold"), run.rec.t.size
    received, hat, X = run.rec.received[rows], run.rec.hat[rows], run.leader[rows]  # (E, T, F), ...
    k_bc = np.flatnonzero(run.rec.broadcast)
    assert (~received[:, k_bc]).sum() >= 10
    # at every step: the truth at the last received broadcast (the known start X(0) before the first one)
    last = np.maximum.accumulate(np.where(received, np.arange(T)[None, :, None], 0), axis=1)  # (E, T, F)
    expected = np.take_along_axis(X[:, :, None, :], last[..., None], axis=1)
    np.testing.assert_array_equal(hat, expected)
    # so a lost packet doubles the saw-tooth: ~11.7 m instead of ~5.9 m just before the next broadcast
    before = k_bc[1:] - 1
    err = np.linalg.norm(hat[:, before, :, :3] - X[:, before, None, :3], axis=-1)  # (E, M - 1, F)
    lost = ~received[:, k_bc[:-1]]
    lost[:, 0] = False  # a lost first packet (t = 0) still leaves hold with the known start X(0)
    assert err[lost].min() > 11.0 and err[~lost].max() < 6.0


def test_truth_predictor_gru_estimators_match_ideal(truth_run):
    cfg, run, predictor = truth_run
    late = run.late(cfg)
    lost = run.lost_ready(predictor.history_length)
    assert lost[:, late].sum() >= 5 and predictor.calls  # the GRU rule fires, also after t0
    ideal_err = run.position_error("ideal")
    for name in ("gru", "gru_kf"):
        diff = np.linalg.norm(run.position_error(name) - ideal_err, axis=-1)
        assert diff[:, late].max() < 0.01, (name, diff[:, late].max())
    gru_at_lost = run.hat_error("gru").transpose(0, 2, 1, 3)[lost.transpose(0, 2, 1)]
    np.testing.assert_allclose(gru_at_lost, 0.0, atol=1e-9)  # hard replacement by the (true) prediction


def test_biased_predictor_gru_jumps_and_gru_kf_bounds_it(biased_run):
    cfg, run, predictor = biased_run
    late = run.late(cfg)
    lost = run.lost_ready(predictor.history_length)  # (E, T, F)
    assert lost[:, late].sum() >= 5
    e_gru, e_gru_kf = run.hat_error("gru"), run.hat_error("gru_kf")
    np.testing.assert_allclose(e_gru[lost], np.broadcast_to(OFFSET, (lost.sum(), 10)), atol=1e-9)
    # the jump at the first lost broadcast after a received one (a burst keeps the estimate offset)
    k_bc = np.flatnonzero(run.rec.broadcast)
    fresh = lost[:, k_bc[1:]] & run.rec.received[: run.E, k_bc[:-1]]  # (E, M - 1, F)
    assert fresh.sum() >= 5

    def jumps(name: str) -> np.ndarray:
        hat = run.rec.hat[run.rows(name), :, :, :3]
        return np.linalg.norm(hat[:, k_bc[1:]] - hat[:, k_bc[1:] - 1], axis=-1)[fresh]

    assert jumps("gru").min() > 12.0  # ~14.1 m, the whole offset
    assert jumps("gru_kf").max() < 1.0  # the KF weighs the prediction with R_gru against a tight prior
    assert np.linalg.norm(e_gru_kf[..., :3], axis=-1).max() < 2.5
    max_gru = np.linalg.norm(run.position_error("gru")[:, late], axis=-1).max()
    max_gru_kf = np.linalg.norm(run.position_error("gru_kf")[:, late], axis=-1).max()
    assert max_gru > 3.0
    assert max_gru_kf < 0.25 * max_gru, (max_gru_kf, max_gru)


# ---------------------------------------------------------------------------------------------------------
# the step order (DESIGN §5), driving the estimators by hand


def drive(est, X, broadcast, n_steps, lost=(), packets=None, F=2):
    """Step ``est`` through k = 0 .. n_steps - 1 with the leader on ``X``; broadcast number m is lost if in
    ``lost``; ``packets[k]`` replaces the true packet at step k. Returns per-step (state, X_hat copy)."""
    packets = packets or {}
    B = sum(len(sl) for _, sl in est.blocks)
    st = est.init(np.repeat(X[:1], B, 0), F)
    out, m = [], -1
    for k in range(n_steps):
        leader = np.repeat(X[k][None], B, 0)
        if broadcast[k]:
            m += 1
            received = np.full((B, F), m not in lost)
            packet = packets.get(k, np.broadcast_to(leader[:, None], (B, F, 10)))
            inputs = StepInputs(k, leader, True, received, packet)
        else:
            inputs = StepInputs(k, leader, False, np.zeros((B, F), bool), np.zeros((B, F, 10)))
        st, X_hat = est.step(st, inputs)
        out.append((st, np.array(X_hat)))
    return out


@pytest.mark.parametrize("first_lost", [False, True], ids=["t0-received", "t0-lost"])
def test_first_step_has_no_predict_and_later_steps_do(leader_path, first_lost):
    X, bc = leader_path
    est = build_estimator(config(), list(ALL), 1, ShiftPredictor())
    (_, hat0), (_, hat1) = drive(est, X, bc, 2, lost={0} if first_lost else ())
    np.testing.assert_allclose(hat0, np.broadcast_to(X[0], hat0.shape), rtol=0, atol=1e-12)  # the known start
    hold, kf_rows = hat1[1], hat1[2:]
    np.testing.assert_array_equal(hold, np.broadcast_to(X[0], hold.shape))
    moved = np.linalg.norm(kf_rows[..., :3] - X[0, :3], axis=-1)
    np.testing.assert_allclose(moved, 1.5 * 0.1, rtol=1e-3)  # one predict: U dt along the initial heading
    assert np.abs(kf_rows[..., :3] - X[1, :3]).max() < 5e-3  # close to the truth one step later


@pytest.mark.parametrize("mode", ["kf", "gru", "gru_kf"])
def test_received_noise_free_packet_is_a_near_reset(leader_path, mode):
    X, bc = leader_path
    est = build_estimator(config(), [mode], 1, ShiftPredictor())
    k = np.flatnonzero(bc)[1]
    z = np.broadcast_to(X[k] + DELTA, (1, 2, 10))
    prior = drive(est, X, bc, k + 1, lost={1})[-1][1]  # lost, nothing to replace it yet: the prior
    post = drive(est, X, bc, k + 1, packets={k: z})[-1][1]
    gain = (post - prior) / (z - prior)
    assert gain.min() >= 0.99, gain.min(axis=(0, 1))
    assert gain.max() <= 1.0 + 1e-9


def test_lost_packet_before_the_history_is_full_is_predict_only(leader_path):
    X, bc = leader_path
    predictor = ShiftPredictor(history_length=3)
    est = build_estimator(config(), ["kf", "gru", "gru_kf"], 1, predictor)  # rows 0, 1, 2
    family: KalmanFamily = est.blocks[0][0]
    k_bc = np.flatnonzero(bc)
    steps = drive(est, X, bc, k_bc[3] + 1, lost={1, 2, 3})  # m = 0 received; m = 1, 2 not ready; m = 3 ready
    hats = np.stack([h for _, h in steps])  # (T, 3, F, 10)
    before = slice(0, k_bc[3])
    np.testing.assert_array_equal(hats[before, 1], hats[before, 0])  # gru == kf while the buffer fills
    np.testing.assert_array_equal(hats[before, 2], hats[before, 0])  # gru_kf == kf
    # kf on a lost packet: predict only, the covariance grows
    (b_prev,), (b_lost,) = steps[k_bc[1] - 1][0], steps[k_bc[1]][0]
    x_pred, P_pred = family.backend.predict(b_prev.x, b_prev.P, b_prev.nu)
    np.testing.assert_array_equal(b_lost.x, x_pred)
    np.testing.assert_array_equal(b_lost.P, P_pred)
    assert (np.diagonal(b_lost.P, axis1=-2, axis2=-1) > np.diagonal(b_prev.P, axis1=-2, axis2=-1)).all()
    # m = 3: one GRU call for the gru and gru_kf rows, on [packet 0, estimate at m = 1, estimate at m = 2]
    assert len(predictor.calls) == 1
    h = predictor.calls[0]
    assert h.shape == (2 * 2, 3, 10)
    expected = np.stack([np.broadcast_to(X[0], (2, 10)), hats[k_bc[1], 1], hats[k_bc[2], 1]], 1)  # (F, 3, 10)
    np.testing.assert_array_equal(h, np.concatenate([expected, expected]))
    (b_now,) = steps[k_bc[3]][0]
    z = hats[k_bc[2], 1] + OFFSET
    np.testing.assert_array_equal(hats[-1, 1], z)  # gru: X_hat := prediction
    np.testing.assert_array_equal(b_now.P[1], np.broadcast_to(np.diag(R_GRU), (2, 10, 10)))  # P := R_gru
    x_kf, P_kf = b_now.x[0], b_now.P[0]  # kf row: the prior that gru_kf updates
    x_ref, P_ref, _ = kalman.update(x_kf, P_kf, z, np.ones(2, bool), np.diag(R_GRU))
    np.testing.assert_allclose(hats[-1, 2], x_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b_now.P[2], P_ref, rtol=0, atol=1e-15)
    assert 0.0 < np.linalg.norm(hats[-1, 2, :, :2] - x_kf[:, :2], axis=-1).max() < 1.0  # a small pull


def test_gru_modes_need_a_predictor():
    with pytest.raises(ValueError, match="predictor"):
        build_estimator(config(), ["kf", "gru_kf"], 1, None)
    build_estimator(config(), ["ideal", "hold", "kf"], 1, None)  # no GRU, no predictor needed


# ---------------------------------------------------------------------------------------------------------
# batched vs filterpy KF backend, through the estimator


def test_filterpy_backend_matches_batched_through_the_estimator():
    names = ("kf", "gru", "gru_kf")
    cfg = config(60.0, names=names, episodes=2, loss_rate=0.3)
    fp_cfg = replace(cfg, kalman=replace(cfg.kalman, backend=KFBackendKind.filterpy))
    p_batched, p_filterpy = ExtrapolatingPredictor(), ExtrapolatingPredictor()
    batched, filterpy = simulate(cfg, p_batched), simulate(fp_cfg, p_filterpy)
    assert batched.lost_ready(3).any() and len(p_batched.calls) == len(p_filterpy.calls) > 0
    assert batched.rec.received[: batched.E].any()
    np.testing.assert_allclose(filterpy.rec.hat, batched.rec.hat, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------------------------------------
# positioning noise


NOISE = [0.1, 0.005, 0.01, 0.001]  # std: position m, angle rad, speed m/s, rate rad/s (MATH §7)
SIGMA = expand_groups(NOISE)


def test_r_true_is_the_noise_covariance_with_noise_and_a_near_reset_without():
    np.testing.assert_array_equal(r_true(config(noise=NOISE)), np.diag(SIGMA**2))
    np.testing.assert_array_equal(r_true(config()), np.diag(expand_groups(KalmanConfig().r_true)))


def test_kf_filters_positioning_noise_hold_passes_it_through():
    cfg = config(names=("hold", "kf"), episodes=2, kind=ChannelKind.none, noise=NOISE)
    run = simulate(cfg)
    _, _, noise = evaluate.draw_channel(cfg, run.E, 2)  # (E, M, 1, 10), common to both followers
    bc = run.rec.broadcast
    held = run.hat_error("hold")[:, bc]  # (E, M, F, 10)
    np.testing.assert_allclose(held, np.broadcast_to(noise, held.shape), rtol=0, atol=1e-9)
    late = run.late(cfg)
    rms = np.sqrt((run.hat_error("kf")[:, late] ** 2).mean(axis=(0, 1, 2))) / SIGMA  # per component, in sigma
    assert rms.max() < 0.9, rms  # filtering helps on every component ...
    assert rms.mean() < 0.75, rms  # ... by a clear margin
    raw = np.sqrt((held[:, late[bc]] ** 2).mean(axis=(0, 1, 2))) / SIGMA  # the packets themselves
    assert raw.min() > 0.6 and raw.max() < 1.5, raw

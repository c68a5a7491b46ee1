"""The ``imm`` estimator (uuvgrukf.estimators.imm, uuvgrukf.kernels.imm): filterpy's IMMEstimator as the oracle,
one mode = the kf, known answers for the mode probabilities, and the end-to-end path."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from conftest import helix_leader, run_cli, short_config

from uuvgrukf.config import ChannelConfig, EvaluateConfig, KalmanConfig, load, to_dict, validate
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import StepInputs
from uuvgrukf.estimators.imm import IMM, imm_params, mode_labels
from uuvgrukf.estimators.registry import r_true
from uuvgrukf.kernels import imm, kalman
from uuvgrukf.stages import evaluate
from uuvgrukf.state import expand_groups

DT = 0.1
P0 = 0.01 * np.eye(10)
R_TRUE = np.diag(expand_groups(KalmanConfig().r_true))


def linear_bank(rng: np.random.Generator, n: int) -> imm.IMMParams:
    """n linear modes with different F and Q and an asymmetric M (filterpy's KalmanFilter is linear)."""
    A0 = kalman.transition_matrix(DT)
    F = np.stack([A0 + (0 if j == 0 else 0.02) * rng.normal(size=(10, 10)) for j in range(n)])
    Q = np.stack([np.diag(rng.uniform(1e-4, 1e-2, 10) * (1 + 5 * j)) for j in range(n)])
    M = rng.uniform(0.02, 0.2, (n, n)) + np.diag(rng.uniform(1.0, 3.0, n))
    M /= M.sum(1, keepdims=True)  # rows sum to 1, not symmetric: catches a transposed M
    means = tuple(kalman.mean_transition("cv", F[j], DT) for j in range(n))
    return imm.IMMParams(names=tuple(f"m{j}" for j in range(n)), means=means, A=F, Q=Q, M=M)


def filterpy_imm(params: imm.IMMParams, x0: np.ndarray, mu0: np.ndarray, R: np.ndarray):
    from filterpy.kalman import IMMEstimator, KalmanFilter

    filters = []
    for j in range(params.n):
        f = KalmanFilter(dim_x=10, dim_z=10)
        f.x, f.P = x0.reshape(10, 1).copy(), P0.copy()
        f.F, f.Q, f.H, f.R = params.A[j].copy(), params.Q[j].copy(), np.eye(10), R.copy()
        filters.append(f)
    return IMMEstimator(filters, mu0.copy(), params.M.copy())


def filterpy_lost_cycle(o) -> None:
    """A cycle without a measurement for filterpy's IMMEstimator: mu <- cbar (the textbook IMM; filterpy's own
    predict leaves mu at the last posterior), then its mixing weights and combined estimate for that mu."""
    o.mu = o.cbar.copy()
    o._compute_mixing_probabilities()
    o._compute_state_estimate()


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.kernel_free
def test_batched_imm_equals_filterpy_imm_estimator_with_random_losses(n):
    """Every step a broadcast (one IMM cycle per step, as filterpy's predict/update), 40 % of packets lost:
    lost = filterpy's predict without update, then mu <- cbar. X_hat, mu, P_hat and every mode's x, P agree to
    1e-10."""
    rng = np.random.default_rng(11 + n)
    B, F, T = 3, 2, 60
    params = linear_bank(rng, n)
    G = rng.normal(size=(10, 10)) * 0.05
    R = G @ G.T + np.diag(rng.uniform(0.01, 0.1, 10))
    mu0 = rng.uniform(0.2, 1.0, n)
    x0 = rng.normal(size=(B, 10)) * 0.1
    truth = x0[:, None, :] + np.cumsum(rng.normal(size=(B, T, 10)) * 0.05, axis=1)
    packets = truth[:, :, None, :] + rng.normal(size=(B, T, F, 10)) * 0.1
    received = rng.random((B, T, F)) > 0.4
    est = IMM(params, P0=P0, R_true=R, mu0=mu0)
    belief = est.init(x0, F)
    oracles = [[filterpy_imm(params, x0[b], mu0, R) for _ in range(F)] for b in range(B)]
    for k in range(T):
        belief, X_hat = est.step(belief, StepInputs(k, truth[:, k], True, received[:, k], packets[:, k]))
        _, P_hat = imm.combine(belief.x, belief.P, belief.mu)
        for b in range(B):
            for f in range(F):
                o = oracles[b][f]
                if k >= 1:
                    o.predict()
                if received[b, k, f]:
                    o.update(packets[b, k, f].reshape(10, 1))
                else:
                    filterpy_lost_cycle(o)
                np.testing.assert_allclose(X_hat[b, f], o.x[:, 0], rtol=0, atol=1e-10)
                np.testing.assert_allclose(est.extras(belief)[b, f], o.mu, rtol=0, atol=1e-10)
                np.testing.assert_allclose(P_hat[b, f], o.P, rtol=0, atol=1e-10)
                for j, kf in enumerate(o.filters):
                    np.testing.assert_allclose(belief.x[b, f, j], kf.x[:, 0], rtol=0, atol=1e-10)
                    np.testing.assert_allclose(belief.P[b, f, j], kf.P, rtol=0, atol=1e-10)
    assert 0 < received.mean() < 1 and not np.allclose(belief.mu, mu0 / mu0.sum())


def kf_reference(cfg, leader0, packets, broadcast, received, coast):
    """The Kalman family's step with the kernels/kalman functions (MATH §4.3-4.4, the coasting rule: beyond
    ``coast`` steps without a packet, a stopped leader at the held pose)."""
    k_cfg, dt = cfg.kalman, cfg.scenario.dt
    A = kalman.transition_matrix(dt)
    model = k_cfg.imm_models[0]
    Q = np.diag(expand_groups(k_cfg.q if model == "kinematic" else k_cfg.q_cv))
    mean = kalman.mean_transition(model, A, dt)
    B, T, F, _ = packets.shape
    x = np.repeat(leader0[:, None], F, 1)
    P = np.broadcast_to(P0, (B, F, 10, 10)).copy()
    nu, since, out = kalman.nu_from_state(x), np.zeros((B, F), dtype=int), np.empty((B, T, F, 10))
    for k in range(T):
        if k >= 1:
            since = since + 1
            x_prev = x
            x, P = mean(x, nu), kalman.predict_covariance(P, A, Q)
            stopped = np.concatenate([x_prev[..., :5], np.zeros_like(x_prev[..., 5:])], -1)
            x = np.where((since > coast)[..., None], stopped, x)
        if broadcast[k]:
            x, P, _ = kalman.update(x, P, packets[:, k], received[:, k], r_true(cfg))
            nu = kalman.nu_from_state(x)
            since = np.where(received[:, k], 0, since)
        out[:, k] = x
    return out


@pytest.mark.parametrize("model", ["kinematic", "cv"])
@pytest.mark.kernel_free
def test_one_mode_imm_equals_the_kf(model):
    """Broadcast every 40 steps, 50 % loss, the coasting rule after 6 s: the one-mode IMM is the KF (1e-12)."""
    cfg = short_config(60.0, kalman=replace(KalmanConfig(), imm_models=[model], imm_q=None, max_coast_s=6.0))
    rng = np.random.default_rng(3)
    B, F, T = 4, 2, 600
    t0 = rng.uniform(0, 100, B)
    truth = helix_leader(t0[:, None] + DT * np.arange(T), wobble=0.3)  # (B, T, 10), a non-steady turn
    packets = truth[:, :, None] + rng.normal(size=(B, T, F, 10)) * np.sqrt(np.diag(R_TRUE))
    broadcast = np.arange(T) % 40 == 0
    received = (rng.random((B, T, F)) > 0.5) & broadcast[None, :, None]
    coast = round(6.0 / DT)
    expected = kf_reference(cfg, truth[:, 0], packets, broadcast, received, coast)
    est = IMM(imm_params(cfg.kalman, DT), P0=P0, R_true=r_true(cfg), max_coast_steps=coast)
    belief = est.init(truth[:, 0], F)
    for k in range(T):
        belief, X_hat = est.step(belief, StepInputs(k, truth[:, k], bool(broadcast[k]), received[:, k],
                                                    packets[:, k]))
        np.testing.assert_allclose(X_hat, expected[:, k], rtol=0, atol=1e-12)
        assert (belief.mu == 1.0).all()
    gaps = np.diff(np.flatnonzero(received[0, :, 0]))
    assert gaps.max() > coast  # the coasting rule was exercised


def test_one_mode_imm_equals_kf_rows_in_a_rollout_and_records_mu():
    """Through the registry and the rollout: imm rows = kf rows (same masks), imm_p_kinematic = 1 on imm
    follower rows and NaN elsewhere in the time series."""
    cfg = short_config(
        60.0, kalman=replace(KalmanConfig(), imm_models=["kinematic"], imm_q=None, max_coast_s=8.0),
        channel=replace(ChannelConfig(), loss_rate=0.5),
        evaluate=replace(EvaluateConfig(), episodes=2, estimators=["kf", "imm"], progress=False),
    )
    validate(cfg)
    rec, names, n = evaluate.simulate(cfg, show_progress=False)
    np.testing.assert_allclose(rec.hat[n:], rec.hat[:n], rtol=0, atol=1e-12)
    p = rec.extras["imm_p_kinematic"]
    assert np.isnan(p[:n]).all() and (p[n:] == 1.0).all()
    ts = evaluate.timeseries_table(rec, names, n, 1)
    col = ts["imm_p_kinematic"]
    assert col[(ts.estimator == "imm") & (ts.vehicle > 0)].eq(1.0).all()
    assert col[(ts.estimator == "kf") | (ts.vehicle == 0)].isna().all()


def run_imm(truth: np.ndarray, models: list[str], period: int = 40, received: np.ndarray | None = None):
    """Feed exact packets of ``truth`` (B, T, 10) to an IMM over ``models``; returns the (B, T, F=1, n) mu."""
    k_cfg = replace(KalmanConfig(), imm_models=models)
    est = IMM(imm_params(k_cfg, DT), P0=P0, R_true=R_TRUE)
    B, T, _ = truth.shape
    broadcast = np.arange(T) % period == 0
    received = np.ones((B, T, 1), dtype=bool) if received is None else received
    belief, mus = est.init(truth[:, 0], 1), np.empty((B, T, 1, len(models)))
    for k in range(T):
        rec_k = received[:, k] & broadcast[k]
        belief, _ = est.step(belief, StepInputs(k, truth[:, k], bool(broadcast[k]), rec_k, truth[:, k, None]))
        mus[:, k] = belief.mu
    return mus


def test_mode_probability_goes_to_the_model_that_predicts_the_packets():
    """A helix is exact for the kinematic model; a straight track with a turning heading (crabbing) is exact for
    constant velocity: the IMM's mu goes to that model, the mu always sum to 1."""
    t = DT * np.arange(400)
    helix = helix_leader(t)[None]
    r, v = 0.03, 1.5
    crab = np.zeros((1, t.size, 10))
    crab[0, :, 0], crab[0, :, 4], crab[0, :, 5], crab[0, :, 9] = v * t, r * t, v, r
    mu_helix = run_imm(helix, ["kinematic", "cv"])
    mu_crab = run_imm(crab, ["kinematic", "cv"])
    assert mu_helix[0, -1, 0, 0] > 0.99 and mu_crab[0, -1, 0, 1] > 0.99
    np.testing.assert_allclose(mu_helix.sum(-1), 1.0, atol=1e-12)


def test_a_lost_packet_moves_mu_to_the_chains_prediction_and_leaves_the_modes():
    """Hand-computed two modes, two cycles: identical modes see the packet at t = 0 with equal likelihoods, so
    mu_1 = M^T mu_0; the packet at t = 4 s is lost, so mu_2 = M^T mu_1 (not mu_1, as filterpy's predict leaves it).
    With M = [[0.8, 0.2], [0.2, 0.8]] and mu_0 = (0.9, 0.1): mu_1 = (0.74, 0.26), mu_2 = (0.644, 0.356)."""
    x = np.random.default_rng(0).normal(size=(3, 2, 2, 10))
    P = np.broadcast_to(P0, (3, 2, 2, 10, 10)).copy()
    mu = np.full((3, 2, 2), 0.5)
    z = np.full((3, 2, 10), np.nan)  # ignored where use is False
    M = imm.switch_matrix(2, 0.1)
    x1, P1, mu1 = imm.update(x, P, mu, M, z, np.zeros((3, 2), dtype=bool), R_TRUE)
    assert np.array_equal(x1, x) and np.array_equal(P1, P)
    np.testing.assert_allclose(mu1, mu @ M, rtol=0, atol=1e-15)

    q = KalmanConfig().q
    k_cfg = KalmanConfig(imm_models=["kinematic", "kinematic"], imm_q=[q, q], imm_switch=0.2)
    est = IMM(imm_params(k_cfg, DT), P0=P0, R_true=R_TRUE, mu0=np.array([0.9, 0.1]))
    helix = helix_leader(DT * np.arange(41))
    belief = est.init(helix[None, 0], 1)
    period = 40  # broadcasts at k = 0 (received) and k = 40 (lost)
    for k in range(41):
        bc = k % period == 0
        rx = np.array([[bc and k == 0]])
        belief, _ = est.step(belief, StepInputs(k, helix[None, k], bc, rx, helix[None, None, k]))
        if k == 0:
            np.testing.assert_allclose(belief.mu[0, 0], [0.74, 0.26], rtol=0, atol=1e-12)
    np.testing.assert_allclose(belief.mu[0, 0], [0.644, 0.356], rtol=0, atol=1e-12)


def test_batch_invariance():
    rng = np.random.default_rng(5)
    t0 = rng.uniform(0, 100, 3)
    truth = helix_leader(t0[:, None] + DT * np.arange(200), wobble=0.5)
    received = rng.random((3, 200, 1)) > 0.3
    together = run_imm(truth, ["kinematic", "cv"], period=10, received=received)
    alone = run_imm(truth[1:2], ["kinematic", "cv"], period=10, received=received[1:2])
    np.testing.assert_array_equal(together[1:2], alone)


def test_switch_matrix_and_labels():
    M = imm.switch_matrix(3, 0.06)
    np.testing.assert_allclose(M.sum(1), 1.0)
    assert M[0, 0] == pytest.approx(0.94) and M[0, 2] == pytest.approx(0.03)
    assert mode_labels(["kinematic", "cv"]) == ("kinematic", "cv")
    assert mode_labels(["kinematic", "kinematic", "cv"]) == ("kinematic0", "kinematic1", "cv")


@pytest.mark.parametrize(("key", "value"), [
    ("imm_models", ["kinematic", "spline"]), ("imm_q", [[1e-4, 1e-7, 1e-6, 1e-8]]), ("imm_switch", 1.0),
    ("imm_mu0", [1.0, 0.0]), ("imm_mu0", [1.0]),
])
def test_bad_imm_settings_name_the_key(key, value):
    data = to_dict(short_config())
    data["kalman"][key] = value
    with pytest.raises(UserError, match=f"kalman.{key}"):
        load(data)


def test_cli_end_to_end_with_imm(tmp_path):
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[ideal,hold,kf,imm]", "channel.loss_rate=0.3",
                   "hydra.run.dir=run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = tmp_path / "run"
    assert json.loads((run / "summary.json").read_text())["estimators"] == ["ideal", "hold", "kf", "imm"]
    ts = pd.read_parquet(run / "timeseries.parquet")
    p = ts[["imm_p_kinematic", "imm_p_cv"]]
    on = (ts.estimator == "imm") & (ts.vehicle > 0)
    assert p[~on].isna().all().all() and p[on].notna().all().all()
    np.testing.assert_allclose(p[on].sum(axis=1), 1.0, atol=1e-12)
    m = pd.read_parquet(run / "metrics.parquet")
    assert set(m.estimator) == {"ideal", "hold", "kf", "imm"}

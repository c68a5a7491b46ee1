"""Batched KF kernel (MATH §4.3, §4.4) against filterpy, known answers, and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import helix_leader
from hypothesis import given, settings
from hypothesis import strategies as st

from uuvgrukf.estimators.kf_backends import BatchedKF, FilterpyKF, make_backend
from uuvgrukf.kernels import kalman
from uuvgrukf.kernels.kinematics import body_to_ned, ned_to_body
from uuvgrukf.state import expand_groups

DT = 0.1
STEPS_PER_BROADCAST = 40  # 4 s broadcast period at dt = 0.1 s
Q_KF = np.diag(expand_groups([1e-4, 1e-7, 1e-6, 1e-8]))  # MATH §7, per dt
R_TRUE = np.diag(expand_groups([1e-6, 1e-10, 1e-8, 1e-12]))  # MATH §7
R_LARGE = np.diag(expand_groups([0.25, 1e-4, 2.5e-3, 4e-6]))  # R_gru-like floor, MATH §7
P0 = 0.01 * np.eye(10)


def helix_nu() -> np.ndarray:
    X0 = helix_leader(0.0)
    return ned_to_body(X0[:5], X0[5:])


def run_sequence(backend, x, P, z_seq, use_seq, update_steps, R):
    """Drive a backend like an estimator: predict each step, update at ``update_steps``, nu_hat from x."""
    nu_hat = kalman.nu_from_state(x)
    xs, Ps = [], []
    for k in range(z_seq.shape[0]):
        if k > 0:
            x, P = backend.predict(x, P, nu_hat)
        if update_steps[k]:
            x, P = backend.update(x, P, z_seq[k], use_seq[k], R)
            nu_hat = kalman.nu_from_state(x)
        xs.append(x)
        Ps.append(P)
    return np.stack(xs), np.stack(Ps)


@pytest.mark.parametrize("transition", ["kinematic", "cv"])
@pytest.mark.parametrize("R_name", ["true", "large"])
def test_batched_equals_filterpy_on_random_sequences(transition, R_name):
    rng = np.random.default_rng(1234)
    batch, n_steps = (3, 2), 300
    R = R_TRUE if R_name == "true" else R_LARGE
    A = kalman.transition_matrix(DT)
    t0 = rng.uniform(0.0, 200.0, batch)
    X_true = helix_leader(t0[None] + DT * np.arange(n_steps)[:, None, None])  # (T, 3, 2, 10)
    sigma = np.sqrt(np.diag(R))
    z_seq = X_true + rng.normal(size=X_true.shape) * sigma
    z_seq[..., 4] += 2 * np.pi * rng.integers(-2, 3, size=z_seq.shape[:-1])  # yaw aliases: must be wrapped
    use_seq = rng.random((n_steps, *batch)) > 0.3
    update_steps = np.arange(n_steps) % 10 == 0
    x0 = X_true[0] + rng.normal(size=X_true[0].shape) * 0.05
    P0_b = np.broadcast_to(P0, (*batch, 10, 10)).copy()
    kw = dict(A=A, Q=Q_KF, transition=transition, dt=DT, substeps=2)
    xb, Pb = run_sequence(make_backend("batched", **kw), x0, P0_b, z_seq, use_seq, update_steps, R)
    xf, Pf = run_sequence(make_backend("filterpy", **kw), x0, P0_b, z_seq, use_seq, update_steps, R)
    assert xb.shape == xf.shape == (n_steps, *batch, 10)
    np.testing.assert_allclose(xb, xf, rtol=0, atol=1e-10)
    np.testing.assert_allclose(Pb, Pf, rtol=1e-10, atol=1e-10 * np.abs(Pf).max())  # P spans 1e-12..1e-2
    # the sequence really exercised updates on both sides of the mask
    assert 0 < use_seq[update_steps].mean() < 1
    assert not np.allclose(xb[-1], x0)


def test_all_false_mask_leaves_belief_bit_identical():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 3, 10))
    P = np.broadcast_to(P0, (4, 3, 10, 10)) + 0.0
    z = x + rng.normal(size=x.shape)
    use = np.zeros((4, 3), dtype=bool)
    x_new, P_new, K = kalman.update(x, P, z, use, R_TRUE)
    assert np.array_equal(x_new, x) and np.array_equal(P_new, P)
    assert not K.any()
    for backend in (
        BatchedKF(kalman.transition_matrix(DT), Q_KF, "kinematic", DT),
        FilterpyKF(kalman.transition_matrix(DT), Q_KF, "kinematic", DT),
    ):
        xb, Pb = backend.update(x, P, z, use, R_TRUE)
        assert np.array_equal(xb, x) and np.array_equal(Pb, P)


def test_partial_mask_updates_only_used_rows_and_is_batch_invariant():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 10))
    P = np.broadcast_to(P0, (5, 10, 10)) + 0.0
    z = x + rng.normal(size=x.shape)
    use = np.array([True, False, True, False, True])
    R = np.stack([R_TRUE, R_LARGE, R_LARGE, R_TRUE, R_LARGE])  # per-row R, broadcast (..., 10, 10)
    x_new, P_new, _ = kalman.update(x, P, z, use, R)
    assert np.array_equal(x_new[~use], x[~use]) and np.array_equal(P_new[~use], P[~use])
    assert not np.allclose(x_new[use], x[use])
    for b in range(5):  # row b alone equals row b in the batch
        xb, Pb, _ = kalman.update(x[b : b + 1], P[b : b + 1], z[b : b + 1], use[b : b + 1], R[b])
        np.testing.assert_allclose(xb[0], x_new[b], rtol=0, atol=1e-14)
        np.testing.assert_allclose(Pb[0], P_new[b], rtol=0, atol=1e-14)


def test_variant_b_follows_helix_over_one_broadcast_period_and_euler_does_not():
    nu = helix_nu()
    x = helix_leader(0.0)
    x_euler = x.copy()
    for _ in range(STEPS_PER_BROADCAST):
        x = kalman.propagate_mean_kinematic(x, nu, DT)
        eta = x_euler[:5] + DT * body_to_ned(x_euler[:5], nu)  # one explicit Euler step
        x_euler = np.concatenate([eta, body_to_ned(eta, nu)])
    X_end = helix_leader(STEPS_PER_BROADCAST * DT)
    assert np.max(np.abs(x[:3] - X_end[:3])) < 1e-6
    assert np.max(np.abs(x - X_end)) < 1e-6
    assert np.max(np.abs(x_euler[:3] - X_end[:3])) > 1e-6  # the test discriminates RK4 from Euler


def test_variant_b_batched_and_substeps_agree():
    nu = helix_nu()
    t = np.array([[0.0, 12.3], [100.0, 733.0]])
    X = helix_leader(t)
    one = kalman.propagate_mean_kinematic(X, np.broadcast_to(nu, (2, 2, 5)), 4.0, substeps=40)
    ten = kalman.propagate_mean_kinematic(X, np.broadcast_to(nu, (2, 2, 5)), 4.0, substeps=400)
    np.testing.assert_allclose(one, helix_leader(t + 4.0), rtol=0, atol=1e-6)
    np.testing.assert_allclose(one, ten, rtol=0, atol=1e-6)
    alone = kalman.propagate_mean_kinematic(X[1, 0], nu, 4.0, substeps=40)
    np.testing.assert_allclose(alone, one[1, 0], rtol=0, atol=1e-14)


def test_cv_prediction_and_covariance_propagation():
    rng = np.random.default_rng(2)
    A = kalman.transition_matrix(DT)
    assert np.array_equal(A[:5, 5:], DT * np.eye(5)) and np.array_equal(A[5:, :5], np.zeros((5, 5)))
    x = rng.normal(size=(2, 10))
    L = rng.normal(size=(2, 10, 10))
    P = L @ np.swapaxes(L, -1, -2)
    x_new, P_new = kalman.predict(x, P, None, A, Q_KF, "cv", DT)
    np.testing.assert_allclose(x_new[:, :5], x[:, :5] + DT * x[:, 5:], atol=1e-14)
    np.testing.assert_allclose(x_new[:, 5:], x[:, 5:], atol=0)
    np.testing.assert_allclose(P_new, A @ P @ A.T + Q_KF, atol=1e-14)
    with pytest.raises(ValueError, match="transition"):
        kalman.predict(x, P, None, A, Q_KF, "constant", DT)
    with pytest.raises(ValueError, match="backend"):
        make_backend("scipy", A=A, Q=Q_KF, transition="cv", dt=DT)


def test_nu_from_state_inverts_body_to_ned():
    rng = np.random.default_rng(3)
    eta = rng.normal(size=(3, 5)) * [10, 10, 10, 0.3, 3]
    nu = rng.normal(size=(3, 5))
    x = np.concatenate([eta, body_to_ned(eta, nu)], -1)
    np.testing.assert_allclose(kalman.nu_from_state(x), nu, atol=1e-12)


def _predict_period(x, P, nu, A, n=STEPS_PER_BROADCAST):
    for _ in range(n):
        x, P = kalman.predict(x, P, nu, A, Q_KF, "kinematic", DT)
    return x, P


def test_noise_free_packet_after_one_broadcast_period_gets_gain_at_least_099():
    A = kalman.transition_matrix(DT)
    x, P = _predict_period(helix_leader(0.0), P0, helix_nu(), A)
    z = helix_leader(STEPS_PER_BROADCAST * DT)
    _, _, K = kalman.update(x, P, z, np.array(True), R_TRUE)
    assert np.all(np.diag(K) >= 0.99), np.diag(K)


@pytest.mark.parametrize(("R_angle", "near_reset"), [(1e-10, True), (1e-4, False)])
def test_gain_in_steady_broadcast_cycle(R_angle, near_reset):
    """After many 4-s cycles the gain stays >= 0.99 with R_true; a large angle R (MATH §7: avoid) fails."""
    A = kalman.transition_matrix(DT)
    R = R_TRUE.copy()
    R[3, 3] = R[4, 4] = R_angle
    nu, x, P = helix_nu(), helix_leader(0.0), P0
    for cycle in range(1, 6):
        x, P = _predict_period(x, P, nu, A)
        x, P, K = kalman.update(x, P, helix_leader(cycle * STEPS_PER_BROADCAST * DT), np.array(True), R)
        nu = kalman.nu_from_state(x)
    assert bool(np.all(np.diag(K) >= 0.99)) is near_reset, np.diag(K)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    transition=st.sampled_from(["kinematic", "cv"]),
    log_r=st.floats(-12.0, 0.0),
    every=st.integers(1, 40),
)
def test_covariance_stays_symmetric_positive_definite(seed, transition, log_r, every):
    rng = np.random.default_rng(seed)
    A = kalman.transition_matrix(DT)
    R = np.diag(10.0 ** (log_r + rng.uniform(-1, 1, 10)))
    x = helix_leader(rng.uniform(0, 300, (3,)))
    P = np.broadcast_to(P0, (3, 10, 10)) + 0.0
    nu = kalman.nu_from_state(x)
    for k in range(1, 121):
        x, P = kalman.predict(x, P, nu, A, Q_KF, transition, DT)
        if k % every == 0:
            z = x + rng.normal(size=x.shape) * np.sqrt(np.diag(R))
            x, P, _ = kalman.update(x, P, z, rng.random(3) > 0.3, R)
            nu = kalman.nu_from_state(x)
        scale = np.abs(P).max()
        assert np.max(np.abs(P - np.swapaxes(P, -1, -2))) <= 1e-9 * scale
        assert np.all(np.linalg.eigvalsh(P) > 0)


def test_filterpy_adapter_always_passes_columns():
    A = kalman.transition_matrix(DT)
    backend = FilterpyKF(A, Q_KF, "kinematic", DT)
    x = helix_leader(np.array([[0.0, 10.0], [20.0, 30.0], [40.0, 50.0]]))
    P = np.broadcast_to(P0, (3, 2, 10, 10)) + 0.0
    x, P = backend.predict(x, P, kalman.nu_from_state(x))
    assert backend.filters.shape == (3, 2)
    assert all(kf.x.shape == (10, 1) for kf in backend.filters.flat)
    x, P = backend.update(x, P, x + 0.01, np.ones((3, 2), dtype=bool), R_TRUE)
    assert x.shape == (3, 2, 10) and P.shape == (3, 2, 10, 10)
    assert all(kf.x.shape == (10, 1) for kf in backend.filters.flat)


def test_filterpy_shape_trap_that_the_adapter_avoids():
    """DESIGN §10a: a 1-D z with H passed turns filterpy's state into a matrix."""
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=10, dim_z=10)
    kf.x = helix_leader(0.0).reshape(10, 1)
    kf.update(helix_leader(0.0), R=R_TRUE, H=np.eye(10))
    assert kf.x.shape != (10, 1)


@pytest.mark.parametrize("backend_name", ["batched", "filterpy"])
@pytest.mark.parametrize("index", [3, 4])
def test_angle_innovation_is_wrapped(backend_name, index):
    A = kalman.transition_matrix(DT)
    backend = make_backend(backend_name, A=A, Q=Q_KF, transition="kinematic", dt=DT)
    x = helix_leader(np.array([3.0]))
    x[..., 4] += 4 * np.pi  # unwrapped yaw in state
    P = P0[None] + 0.0
    use = np.array([True])
    z = x.copy()
    z[..., index] += 2 * np.pi  # same attitude, different branch: no correction
    x_new, _ = backend.update(x, P, z, use, R_TRUE)
    np.testing.assert_allclose(x_new, x, rtol=0, atol=1e-9)
    z[..., index] -= 4 * np.pi - 0.01  # 0.01 rad ahead, two branches down: correct by about +0.01
    x_new, _ = backend.update(x, P, z, use, R_TRUE)
    assert x_new[0, index] - x[0, index] == pytest.approx(0.01, rel=1e-3)

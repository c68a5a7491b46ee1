"""Ocean current and its disturbance on the linearised plant (MATH Eq. 3-5, §2.6): answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.kernels.current import current_ned, disturbance, make_current
from uuvgrukf.sim.params import build_params, nominal_episodes

GAINS = np.array([0.05, 0.2, 0.5])  # K_c = diag(1/T_u, 1/T_v, 1/T_w) with T = 20, 5, 2 s: distinct per axis


def current(speed, direction=0.0, vertical=0.0, variation=0.0, frequency=0.0, gains=GAINS):
    """One episode's current (B = 1)."""
    return make_current(np.array([speed]), np.array([direction]), np.array([vertical]), variation, frequency, gains)


def attitude(theta: float, psi: float) -> np.ndarray:
    """One vehicle's eta (B = 1, N = 1) at an arbitrary position."""
    return np.array([[[12.0, -3.0, 40.0, theta, psi]]])


def test_eq3_the_current_vector_from_speed_direction_and_vertical_angle():
    p = make_current(
        speed=np.array([0.2, 0.2, 0.3, 0.4]), direction=np.radians([0.0, 90.0, 30.0, 0.0]),
        vertical=np.radians([0.0, 45.0, 0.0, 30.0]), variation=0.0, frequency=0.0, gains=GAINS,
    )
    s3 = math.sqrt(3.0)
    expected = [
        [0.2, 0.0, 0.0],  # northward
        [0.0, 0.2, 0.0],  # eastward: beta = 90 deg, whatever alpha
        [0.15 * s3, 0.15, 0.0],  # 30 deg east of north
        [0.2 * s3, 0.0, 0.2],  # north and 30 deg down (w positive down, NED)
    ]
    np.testing.assert_allclose(p.base, expected, atol=1e-15)
    np.testing.assert_allclose(current_ned(p, 123.0), expected, atol=1e-15)  # no variation: constant


def test_current_along_the_heading_pushes_with_the_surge_gain_across_it_with_the_sway_gain():
    p = current(0.2)  # 0.2 m/s northward
    # heading north: nu_c = [0.2, 0, 0], K_c nu_c = [0.01, 0, 0], back to NED: 0.01 northward
    np.testing.assert_allclose(disturbance(p, attitude(0.0, 0.0), 0.0), [[[0.01, 0, 0, 0, 0]]], atol=1e-15)
    # heading east: nu_c = J1^T V = [0, -0.2, 0] (from port), K_c nu_c = [0, -0.04, 0], in NED 0.04 northward
    np.testing.assert_allclose(disturbance(p, attitude(0.0, math.pi / 2), 0.0), [[[0.04, 0, 0, 0, 0]]], atol=1e-15)
    # heading south-west (225 deg): the current splits equally on surge and sway
    d = disturbance(p, attitude(0.0, math.radians(225.0)), 0.0)
    np.testing.assert_allclose(d, [[[0.2 * (0.05 + 0.2) / 2, 0.2 * (0.05 - 0.2) / 2, 0, 0, 0]]], atol=1e-15)


def test_pitched_vehicle_shares_a_horizontal_current_between_surge_and_heave():
    """theta = 0.3, psi = 0, V = 0.2 north: nu_c = [0.2 c, 0, 0.2 s]; J1 K_c nu_c by hand."""
    theta = 0.3
    c, s = math.cos(theta), math.sin(theta)
    d = disturbance(current(0.2), attitude(theta, 0.0), 0.0)
    x = 0.2 * (GAINS[0] * c * c + GAINS[2] * s * s)
    z = 0.2 * (GAINS[2] - GAINS[0]) * s * c
    np.testing.assert_allclose(d, [[[x, 0.0, z, 0.0, 0.0]]], atol=1e-15)


def test_equal_gains_give_k_times_the_current_whatever_the_attitude():
    """K_c = k I commutes with the rotation: d = k V_c^n for any theta, psi (J1 J1^T = I)."""
    p = current(0.3, direction=1.1, vertical=-0.4, gains=np.full(3, 0.1))
    eta = np.zeros((1, 4, 5))
    eta[0, :, 3] = [0.0, 0.08, -0.3, 1.2]
    eta[0, :, 4] = [0.0, 2.0, -7.5, 40.0]  # unwrapped yaw
    d = disturbance(p, eta, 0.0)
    np.testing.assert_allclose(d[..., :3], np.broadcast_to(0.1 * p.base[:, None], (1, 4, 3)), atol=1e-15)
    assert not d[..., 3:].any()


def test_no_current_no_disturbance():
    eta = np.random.default_rng(0).normal(size=(3, 2, 5))
    p = make_current(np.zeros(3), np.array([0.0, 1.0, 2.0]), np.zeros(3), 0.2, 0.01, GAINS)
    d = disturbance(p, eta, 37.0)
    assert d.shape == (3, 2, 5) and not d.any()


@pytest.mark.parametrize(("t", "factor"), [(0.0, 1.0), (50.0, 1.5), (150.0, 0.5), (100.0, 1.0)])
def test_time_varying_speed(t, factor):
    """V_c(t) = V (1 + eps sin(omega t)) with eps = 0.5, omega = pi / 100: 1.5 V at t = 50 s, 0.5 V at 150 s."""
    p = current(0.2, variation=0.5, frequency=math.pi / 100)
    np.testing.assert_allclose(current_ned(p, t), [[0.2 * factor, 0.0, 0.0]], atol=1e-15)
    d = disturbance(p, attitude(0.0, math.pi / 2), t)  # across the current: sway gain
    np.testing.assert_allclose(d, [[[0.2 * factor * GAINS[1], 0, 0, 0, 0]]], atol=1e-15)


def test_each_episode_its_current_each_vehicle_its_attitude():
    """Batched (B, N) against the matrix form J1 K_c J1^T V_c^n, J1 written out as in MATH Eq. 1."""
    rng = np.random.default_rng(3)
    B, N = 3, 4
    p = make_current(rng.uniform(0.1, 0.5, B), rng.uniform(0, 2 * np.pi, B), rng.uniform(-0.5, 0.5, B), 0.2, 0.01,
                     GAINS)
    eta = rng.normal(size=(B, N, 5))
    eta[..., 3] *= 0.1
    eta[..., 4] *= 10.0
    t = 42.0
    d = disturbance(p, eta, t)
    for b in range(B):
        V = p.base[b] * (1 + 0.2 * math.sin(0.01 * t))
        for i in range(N):
            th, ps = eta[b, i, 3], eta[b, i, 4]
            ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
            J1 = np.array([[cp * ct, -sp, cp * st], [sp * ct, cp, sp * st], [-st, 0.0, ct]])
            np.testing.assert_allclose(d[b, i, :3], J1 @ np.diag(GAINS) @ J1.T @ V, rtol=0, atol=1e-15)
            assert not d[b, i, 3:].any()


def test_config_to_current_params():
    """Paper scenario: 0.3 m/s at 30 deg, no vertical angle; K_c = 1 / current.time_constants_s."""
    cfg = short_config(20.0)
    p = build_params(cfg, nominal_episodes(cfg)).plant.current
    V = cfg.current.speed
    np.testing.assert_allclose(p.base, [[V * math.cos(math.pi / 6), V * 0.5, 0.0]], atol=1e-15)
    np.testing.assert_allclose(p.gains, 1.0 / np.asarray(cfg.current.time_constants_s), rtol=1e-15)
    assert (p.variation, p.frequency) == (cfg.current.variation, cfg.current.variation_frequency)

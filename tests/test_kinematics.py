import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from uuvgrukf.kernels.kinematics import J1, J, J_inv, body_to_ned, ned_to_body, rot_z, wrap_angle

angles = st.tuples(st.floats(-1.4, 1.4), st.floats(-20.0, 20.0))


@given(angles)
@settings(max_examples=60, deadline=None)
def test_J1_is_a_rotation(ang):
    R = J1(np.array(ang[0]), np.array(ang[1]))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)


@given(angles)
@settings(max_examples=60, deadline=None)
def test_J_inverse_and_block_structure(ang):
    eta = np.array([1.0, -2.0, 3.0, ang[0], ang[1]])
    Jm = J(eta)
    np.testing.assert_allclose(J_inv(eta) @ Jm, np.eye(5), atol=1e-12)
    assert np.all(Jm[:3, 3:] == 0) and np.all(Jm[3:, :3] == 0)
    assert Jm[3, 3] == 1.0 and Jm[3, 4] == 0 and Jm[4, 3] == 0
    assert np.isclose(Jm[4, 4], 1.0 / np.cos(ang[0]))


def test_matrix_free_forms_match_J_batched():
    rng = np.random.default_rng(0)
    eta = rng.normal(size=(4, 3, 5))
    eta[..., 3] *= 0.3
    nu = rng.normal(size=(4, 3, 5))
    np.testing.assert_allclose(body_to_ned(eta, nu), np.einsum("...ij,...j->...i", J(eta), nu), atol=1e-12)
    np.testing.assert_allclose(ned_to_body(eta, body_to_ned(eta, nu)), nu, atol=1e-12)


def test_surge_along_heading_and_dive_needs_negative_pitch():
    # u > 0 with theta < 0 descends (z positive down): z_dot = -u sin(theta)
    eta_dot = body_to_ned(np.array([0, 0, 0, -0.1, np.pi / 2]), np.array([1.0, 0, 0, 0, 0]))
    assert eta_dot[2] > 0 and abs(eta_dot[0]) < 1e-12 and eta_dot[1] > 0


def test_wrap_angle_and_rot_z():
    a = np.array([np.pi + 0.1, -np.pi - 0.1, 7.0, 0.0])
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    R = rot_z(np.array(0.7))
    np.testing.assert_allclose(R @ R.T, np.eye(2), atol=1e-12)

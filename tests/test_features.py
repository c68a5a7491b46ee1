"""GRU features (MATH §6): resampling, encode/target/decode round trips, invariance, normaliser, windows."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import helix_leader

from uuvgrukf.config import Features
from uuvgrukf.predictor.features import (
    INCREMENT_STD_FLOOR,
    Normaliser,
    decode,
    encode,
    history_length,
    make_windows,
    resample,
    target,
)
from uuvgrukf.state import expand_groups

KINDS = list(Features)


def helix(t, psi0=0.3, wobble=0.0):
    """A spiral dive X (T, 10) off the origin, heading along the path; ``wobble``: a non-steady yaw rate."""
    return helix_leader(t, radius=40.0, psi0=psi0, centre=(5.0, -7.0), wobble=wobble)


def rotate_translate(X, a, shift):
    """The trajectory rotated by ``a`` about the vertical axis and translated by ``shift`` (3,)."""
    c, s = np.cos(a), np.sin(a)
    Y = X.copy()
    Y[..., 0] = c * X[..., 0] - s * X[..., 1] + shift[0]
    Y[..., 1] = s * X[..., 0] + c * X[..., 1] + shift[1]
    Y[..., 2] = X[..., 2] + shift[2]
    Y[..., 4] = X[..., 4] + a
    Y[..., 5] = c * X[..., 5] - s * X[..., 6]
    Y[..., 6] = s * X[..., 5] + c * X[..., 6]
    return Y


def test_history_length():
    assert history_length(Features.absolute, 10) == 10
    assert history_length(Features.increment, 10) == 11


def test_resample_picks_integer_steps_despite_accumulated_float_time():
    t = np.cumsum(np.full(2001, 0.1)) - 0.1  # accumulated, not k * dt: 0.1 is not exact in binary
    X = np.arange(2001, dtype=float)[:, None] * np.ones(10)
    Xs = resample(t, X, 4.0)
    np.testing.assert_array_equal(Xs[:, 0], np.arange(0, 2001, 40))
    assert len(Xs) == 51  # t = 0, 4, ..., 200


def test_resample_refuses_a_period_that_is_not_a_multiple_of_dt():
    t = np.arange(100) * 0.3
    with pytest.raises(ValueError, match="multiple"):
        resample(t, np.zeros((100, 10)), 4.0)


def straight_run(psi: float, n: int, U: float = 1.5, w: float = 0.1, dt: float = 4.0) -> np.ndarray:
    """n samples, ``dt`` apart, of a run at constant speed U along heading psi, diving at w. ``(n, 10)``."""
    k = np.arange(n)[:, None]
    X = np.zeros((n, 10))
    X[:, 0:3] = np.array([3.0, -4.0, 10.0]) + k * dt * np.array([U * np.cos(psi), U * np.sin(psi), w])
    X[:, 3], X[:, 4] = -0.05, psi
    X[:, 5:8] = [U * np.cos(psi), U * np.sin(psi), w]
    return X


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5, np.pi, 3 * np.pi + 0.2])
def test_increments_of_a_straight_run_are_the_distance_along_the_heading_whatever_the_heading(psi):
    U, w, dt = 1.5, 0.1, 4.0
    X = straight_run(psi, 7, U, w, dt)
    expected = np.array([U * dt, 0.0, w * dt, 0.0, 0.0, U, 0.0, w, 0.0, 0.0])
    np.testing.assert_allclose(encode(Features.increment, X[:6]), np.tile(expected, (5, 1)), atol=1e-12)
    np.testing.assert_allclose(target(Features.increment, X[:6], X[6]), expected, atol=1e-12)
    np.testing.assert_allclose(decode(Features.increment, X[:6], expected), X[6], atol=1e-12)


@pytest.mark.parametrize("psi0", [0.3, -1.9, 7.0])
def test_increments_on_a_circle_are_the_chord_in_the_heading_frame(psi0):
    """On a turn of radius rho at yaw rate r, one period dt is the chord rho [sin(r dt), 1 - cos(r dt)] seen from
    the heading at its start (to starboard) and rho [sin(r dt), -(1 - cos(r dt))] from the heading at its end."""
    rho, r, w, dt = 40.0, 0.03, 0.1, 4.0
    X = helix_leader(np.arange(7) * dt, radius=rho, yaw_rate=r, dive_rate=w, psi0=psi0, centre=(5.0, -7.0))
    a, U = r * dt, rho * r
    tgt = target(Features.increment, X[:6], X[6])
    np.testing.assert_allclose(
        tgt, [rho * np.sin(a), rho * (1 - np.cos(a)), w * dt, 0, a, U * np.cos(a), U * np.sin(a), w, 0, r], atol=1e-12
    )
    last_input = encode(Features.increment, X[:6])[-1]
    np.testing.assert_allclose(
        last_input, [rho * np.sin(a), -rho * (1 - np.cos(a)), w * dt, 0, a, U, 0, w, 0, r], atol=1e-12
    )


@pytest.mark.parametrize("features", KINDS)
def test_decode_inverts_target(features):
    """absolute history -> the perfect target -> decode gives the true next state to round-off."""
    X = helix(np.arange(0, 400, 4.0), wobble=0.5)
    L = history_length(features, 6)
    histories = np.stack([X[i:i + L] for i in range(len(X) - L)])
    nexts = X[L:]
    assert encode(features, histories).shape == (len(nexts), 6, 10)
    out = decode(features, histories, target(features, histories, nexts))
    np.testing.assert_allclose(out, nexts, rtol=0, atol=1e-10)
    if features is Features.absolute:
        np.testing.assert_array_equal(encode(features, histories), histories)


def test_increment_features_are_invariant_to_rotation_about_vertical_and_translation():
    X = helix(np.arange(0, 200, 4.0), wobble=0.5)
    Y = rotate_translate(X, 1.234, np.array([300.0, -50.0, 7.0]))
    L = history_length(Features.increment, 8)
    hx, hy = X[:L], Y[:L]
    np.testing.assert_allclose(encode(Features.increment, hy), encode(Features.increment, hx), atol=1e-10)
    np.testing.assert_allclose(
        target(Features.increment, hy, Y[L]), target(Features.increment, hx, X[L]), atol=1e-10
    )
    # the same raw output maps to the rotated and translated next state
    out = target(Features.increment, hx, X[L])
    np.testing.assert_allclose(decode(Features.increment, hy, out), Y[L], atol=1e-9)
    # absolute features are not invariant (the test can tell the two apart)
    assert not np.allclose(encode(Features.absolute, hy), encode(Features.absolute, hx))


def test_increment_yaw_is_wrapped_and_decoded_unwrapped():
    X = helix(np.arange(0, 40, 4.0), psi0=np.pi - 0.05)
    X[:, 4] += 6 * np.pi  # large unwrapped yaw
    h, nxt = X[:-1], X[-1]
    tgt = target(Features.increment, h, nxt)
    assert abs(tgt[4] - 0.12) < 1e-12  # r * 4 s
    assert decode(Features.increment, h, tgt)[4] == pytest.approx(nxt[4], abs=1e-12)


def test_increment_features_use_the_heading_of_the_last_sample():
    """A straight run north then a last sample with yaw pi/2: increments are rotated by the LAST yaw."""
    h = np.zeros((3, 10))
    h[:, 0] = [0.0, 1.0, 2.0]  # moving north 1 m per sample
    h[:, 5] = 1.0
    h[-1, 4] = np.pi / 2
    x = encode(Features.increment, h)
    np.testing.assert_allclose(x[:, 0:2], [[0.0, -1.0], [0.0, -1.0]], atol=1e-12)  # north is to port
    np.testing.assert_allclose(x[:, 5:7], [[0.0, -1.0], [0.0, -1.0]], atol=1e-12)


def test_normaliser_floors_std_and_round_trips():
    rng = np.random.default_rng(0)
    inputs = rng.normal(size=(50, 4, 10))
    inputs[..., 9] = 0.5  # constant feature
    targets = rng.normal(size=(50, 10)) * 3 + 1
    targets[:, 2] = -2.0
    n = Normaliser.fit(Features.increment, inputs, targets)
    assert n.in_std[9] == INCREMENT_STD_FLOOR[9] == 1e-4
    assert n.out_std[2] == INCREMENT_STD_FLOOR[2] == 1e-2
    np.testing.assert_allclose(n.outputs(n.targets(targets)), targets, atol=1e-12)
    np.testing.assert_allclose(n.inputs(inputs).reshape(-1, 10)[:, :9].mean(0), 0, atol=1e-12)
    m = Normaliser.from_dict(n.to_dict())
    for k in ("in_mean", "in_std", "out_mean", "out_std"):
        np.testing.assert_array_equal(getattr(m, k), getattr(n, k))
    assert Normaliser.fit(Features.absolute, inputs, targets).in_std[9] == 1e-8


def test_expand_groups():
    np.testing.assert_array_equal(expand_groups([1, 2, 3, 4]), [1, 1, 1, 2, 2, 3, 3, 3, 4, 4])


@pytest.mark.parametrize("features", KINDS)
def test_make_windows_never_crosses_episodes(features):
    eps = [np.full((n, 10), float(e)) + np.arange(n)[:, None] * 1e-3 for e, n in enumerate([20, 5, 13])]
    W = 4
    L = history_length(features, W)
    inputs, targets, hist, nexts = make_windows(eps, features, W)
    n_expected = sum(max(len(e) - L, 0) for e in eps)
    assert inputs.shape == (n_expected, W, 10) and targets.shape == (n_expected, 10)
    assert hist.shape == (n_expected, L, 10) and nexts.shape == (n_expected, 10)
    episode_of = np.floor(np.concatenate([hist[..., 0], nexts[:, None, 0]], axis=1) + 1e-9)
    assert (episode_of == episode_of[:, :1]).all()  # every window and its next sample from one episode
    np.testing.assert_array_equal(hist[0], eps[0][:L])
    np.testing.assert_array_equal(nexts[0], eps[0][L])
    np.testing.assert_array_equal(targets, target(features, hist, nexts))


def test_make_windows_with_no_long_enough_episode_is_empty():
    inputs, _, hist, nexts = make_windows([np.zeros((3, 10))], Features.increment, 5)
    assert inputs.shape == (0, 5, 10) and hist.shape == (0, 6, 10) and nexts.shape == (0, 10)

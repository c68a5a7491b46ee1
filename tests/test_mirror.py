"""Left turns are mirrored right turns: the increment features and the GRU predictor respect that exactly."""

from __future__ import annotations

import numpy as np
import torch
from conftest import helix_leader

from uuvgrukf.config import Features
from uuvgrukf.predictor.features import MIRROR, Normaliser, encode, make_windows, target
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.training import inference_copy, predict_next


def reflect(X: np.ndarray) -> np.ndarray:
    """The world reflected in the vertical x-z plane: y, psi and their rates change sign."""
    out = X.copy()
    out[..., [1, 4, 6, 9]] *= -1.0
    return out


def test_reflection_of_the_world_mirrors_the_increment_features():
    t = np.arange(0, 48.0, 4.0)
    right = helix_leader(t, radius=40.0, yaw_rate=0.035, psi0=0.7, wobble=0.2)  # a non-steady turn
    left = reflect(right)
    assert np.all(left[:, 9] < 0) and np.all(right[:, 9] > 0)
    np.testing.assert_allclose(encode(Features.increment, left), encode(Features.increment, right) * MIRROR,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(target(Features.increment, left[:-1], left[-1]),
                               target(Features.increment, right[:-1], right[-1]) * MIRROR, rtol=0, atol=1e-12)


def test_mirror_averaged_prediction_is_exactly_equivariant_for_any_weights():
    t = np.arange(0, 60.0, 4.0)
    episodes = [helix_leader(t, radius=r, yaw_rate=w, psi0=p, wobble=0.1) for r, w, p in
                [(30.0, 0.03, 0.0), (60.0, 0.02, 1.0), (45.0, 0.04, -2.0)]]
    inputs, targets, hist, _ = make_windows(episodes, Features.increment, 4)
    norm = Normaliser.fit(Features.increment, inputs, targets)
    model = inference_copy(GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(3)))
    right = predict_next(model, norm, Features.increment, hist, mirror=True)
    left = predict_next(model, norm, Features.increment, reflect(hist), mirror=True)
    np.testing.assert_allclose(left, reflect(right), rtol=0, atol=1e-9)
    # without the average a random network is far from symmetric: the test above can fail
    plain_r = predict_next(model, norm, Features.increment, hist)
    plain_l = predict_next(model, norm, Features.increment, reflect(hist))
    assert np.abs(plain_l - reflect(plain_r)).max() > 1e-3


def test_float64_prediction_does_not_depend_on_how_many_rows_a_call_holds():
    t = np.arange(0, 200.0, 4.0)
    inputs, targets, hist, _ = make_windows([helix_leader(t, wobble=0.3)], Features.increment, 10)
    norm = Normaliser.fit(Features.increment, inputs, targets)
    model = inference_copy(GRUPredictor(10, 32, 1, 10, generator=torch.Generator().manual_seed(0)))
    whole = predict_next(model, norm, Features.increment, hist, mirror=True)
    pieces = np.concatenate([predict_next(model, norm, Features.increment, hist[i:i + 3], mirror=True)
                             for i in range(0, len(hist), 3)])
    np.testing.assert_allclose(pieces, whole, rtol=1e-13, atol=1e-12)

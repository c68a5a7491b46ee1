"""Controller oracles (STYLE rule 8): known answers on the double integrator."""

from dataclasses import replace

import numpy as np
import pytest

from uuvgrukf.config import Config, ControllerConfig, load, to_dict
from uuvgrukf.errors import UserError
from uuvgrukf.kernels.controller import ControllerParams, control_step


def params(**kw) -> ControllerParams:
    c = ControllerConfig()
    base = dict(c1=c.c1, k=c.k, h=c.h, beta=c.beta, phi=c.phi, switching="sat", centres=np.array(c.centres),
                width=c.width, gamma=c.gamma, sigma=0.0, dt=0.1, w0=0.0)
    return ControllerParams(**{**base, **kw})


def simulate(p, W0, Delta, steps, x0):
    """Double integrator x_ddot = u + Delta (explicit Euler at dt, exact enough at this step) towards 0."""
    x, v = x0.copy(), np.zeros_like(x0)
    W = np.full(x.shape + (p.centres.size,), W0)
    zero = np.zeros_like(x)
    hist = []
    for _ in range(steps):
        u, W = control_step(p, W, x, v, zero, zero, zero)
        v = v + p.dt * (u + Delta)
        x = x + p.dt * v
        hist.append((x.copy(), W.copy()))
    return hist


def test_errors_decay_without_uncertainty_or_rbf():
    p = params()
    x0 = np.array([[[3.0, -4.0, 2.0, 0.1, -0.15]]])
    hist = simulate(p, 0.0, 0.0, 3000, x0)
    err = np.array([np.abs(h[0]).max() for h in hist])
    assert err[-1] < 1e-3 * np.abs(x0).max()
    # after the reaching phase the error magnitude never grows again (a Lyapunov-like decay)
    tail = err[200:]
    assert np.all(np.diff(tail) <= 1e-12)


def test_rbf_estimate_converges_towards_a_constant_uncertainty():
    p = params(sigma=0.0)
    Delta = np.array([0.05, -0.03, 0.02, 0.004, -0.004])
    hist = simulate(p, 0.0, Delta, 6000, np.zeros((1, 1, 5)))
    x, W = hist[-1]
    from uuvgrukf.kernels.controller import rbf_features

    estimate = np.einsum("...jm,...jm->...j", W, rbf_features(p, x, np.zeros_like(x)))
    np.testing.assert_allclose(estimate[0, 0], Delta, rtol=0.05, atol=2e-4)
    assert np.abs(x).max() < 1e-3  # and the compensated loop holds the target


def test_wrong_adaptation_sign_would_not_converge():
    """The same test with the opposite sign of the adaptive law (gamma < 0) does not find Delta."""
    p = params(gamma=-5.0)
    Delta = np.array([0.05, -0.03, 0.02, 0.004, -0.004])
    hist = simulate(p, 0.0, Delta, 3000, np.zeros((1, 1, 5)))
    x, W = hist[-1]
    from uuvgrukf.kernels.controller import rbf_features

    estimate = np.einsum("...jm,...jm->...j", W, rbf_features(p, x, np.zeros_like(x)))
    assert not np.allclose(estimate[0, 0], Delta, rtol=0.05, atol=2e-4)


def test_gain_condition_is_enforced():
    with pytest.raises(ValueError):
        params(h=1.0, c1=0.04, k=0.04)  # h (c1 + k) = 0.08
    data = to_dict(replace(Config(), controller=replace(ControllerConfig(), h=1.0)))
    with pytest.raises(UserError, match=r"h\*\(c1 \+ k\) > 1/4"):
        load(data)

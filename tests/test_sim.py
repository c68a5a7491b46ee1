"""Rollout properties: the leader on its plan, batch invariance, determinism, RK4 sub-step convergence."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.config import Config, CurrentConfig, GenerateConfig, PlantConfig
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.base import Ideal
from uuvgrukf.sim.params import Episodes, build_params, initial_state, nominal_episodes
from uuvgrukf.sim.rollout import NonFiniteStateError, RolloutInputs, rollout
from uuvgrukf.stages.generate import draw_episodes


def run(cfg: Config, episodes: Episodes, followers: bool = True, backend: str = "numpy"):
    p = build_params(cfg, episodes, with_followers=followers)
    eta0, eta_dot0 = initial_state(cfg, p)
    T, F = p.n_steps, p.n_vehicles - 1
    inputs = RolloutInputs(broadcast=np.zeros(T, bool), received=np.zeros((p.batch, T, F), bool))
    return rollout(p, Ideal(), eta0, eta_dot0, inputs, backend=backend)


def calm(cfg: Config) -> Config:
    return replace(cfg, current=replace(CurrentConfig(), enabled=False),
                   plant=replace(PlantConfig(), damping=0.0, amplitude=0.0))


@pytest.mark.kernel_free
def test_leader_reproduces_the_helix_without_disturbance():
    cfg = calm(short_config(400.0))
    rec = run(cfg, nominal_episodes(cfg), followers=False)
    late = rec.t >= 250.0
    x, y, z = (rec.eta[0, late, 0, i] for i in range(3))
    radius = np.hypot(x - 0.0, y - cfg.scenario.radius)  # centre (0, R_t) of MATH S1
    np.testing.assert_allclose(radius, cfg.scenario.radius, atol=1e-3)
    np.testing.assert_allclose(rec.eta_dot[0, late, 0, 4], cfg.scenario.yaw_rate, atol=1e-6)
    np.testing.assert_allclose(rec.eta_dot[0, late, 0, 2], cfg.scenario.dive_rate, atol=1e-6)
    np.testing.assert_allclose(np.diff(z) / cfg.scenario.dt, cfg.scenario.dive_rate, atol=1e-5)


@pytest.mark.kernel_free
def test_leader_tracks_within_a_bound_with_current_and_uncertainty():
    cfg = short_config(400.0)
    rec = run(cfg, nominal_episodes(cfg), followers=False)
    late = rec.t >= 100.0
    err = rec.eta[0, late, 0, :3] - rec.eta_d[0, late, 0, :3]
    assert np.abs(err).max() < 0.05
    radius = np.hypot(rec.eta[0, late, 0, 0], rec.eta[0, late, 0, 1] - cfg.scenario.radius)
    assert np.abs(radius - cfg.scenario.radius).max() < 0.05


@pytest.mark.kernel_free
def test_batch_invariance_episode_alone_equals_episode_in_a_batch():
    cfg = replace(short_config(60.0), generate=replace(GenerateConfig(), episodes=5))
    eps = draw_episodes(cfg)
    batch = run(cfg, eps)
    one = eps.select(slice(3, 4))
    alone = run(cfg, one)
    np.testing.assert_allclose(alone.eta[0], batch.eta[3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(alone.eta_dot[0], batch.eta_dot[3], rtol=0, atol=1e-12)


def test_same_seed_same_arrays_and_seed_changes_draws():
    cfg = replace(short_config(20.0), generate=replace(GenerateConfig(), episodes=4))
    a, b = run(cfg, draw_episodes(cfg)), run(cfg, draw_episodes(cfg))
    assert np.array_equal(a.eta, b.eta) and np.array_equal(a.u_lin, b.u_lin)
    other = draw_episodes(replace(cfg, seed=1))
    assert not np.array_equal(other.radius, draw_episodes(cfg).radius)


def test_rk4_substeps_converge():
    cfg = short_config(300.0)
    # the compiled loop (equal to the numpy one: tests/test_backends.py), ten substeps of 300 s in seconds
    one = run(cfg, nominal_episodes(cfg), backend="numba")
    ten = run(replace(cfg, plant=replace(cfg.plant, substeps=10)), nominal_episodes(cfg), backend="numba")
    assert np.abs(one.eta[..., :3] - ten.eta[..., :3]).max() < 1e-4


def test_non_finite_state_names_episode_vehicle_and_time():
    cfg = short_config(20.0)
    p = build_params(cfg, nominal_episodes(cfg, 2))
    eta0, eta_dot0 = initial_state(cfg, p)
    eta0[1, 2, 0] = np.nan
    T = p.n_steps
    inputs = RolloutInputs(broadcast=np.zeros(T, bool), received=np.zeros((2, T, 2), bool))
    with pytest.raises(NonFiniteStateError, match=r"episode 1.*vehicle 2.*t = 0\.00 s") as info:
        rollout(p, Ideal(), eta0, eta_dot0, inputs, row_names=["episode 0", "episode 1"])
    assert isinstance(info.value, UserError)


@pytest.mark.kernel_free
def test_any_number_of_followers():
    """N is taken from the formation config: three followers in a row behind the leader."""
    from uuvgrukf.config import FormationConfig

    cfg = short_config(120.0)
    offsets = [[-10.0, 0.0, 0.0], [-20.0, 0.0, 0.0], [-10.0, 8.0, 2.0]]
    init = [[-10.0, 0.0, 10.0, 0.0, 0.0, 1.5], [-20.0, 0.0, 10.0, 0.0, 0.0, 1.5], [-10.0, 8.0, 12.0, 0.0, 0.0, 1.5]]
    cfg = replace(cfg, formation=replace(FormationConfig(), offsets=offsets),
                  scenario=replace(cfg.scenario, followers_init=init))
    rec = run(cfg, nominal_episodes(cfg, 2))
    assert rec.eta.shape[2] == 4 and rec.hat.shape[2] == 3
    # each follower starts where scenario.followers_init puts it, heading north at u = 1.5 m/s
    np.testing.assert_array_equal(rec.eta[:, 0, 1:], np.broadcast_to(np.array(init)[:, :5], (2, 3, 5)))
    np.testing.assert_allclose(rec.eta_dot[:, 0, 1:], np.broadcast_to([1.5, 0, 0, 0, 0], (2, 3, 5)), atol=1e-15)
    # each follower's desired pose is its own offset from the leader: rho rotated by psi_1, depth offset added
    psi = rec.eta[:, :, 0, 4]
    c, s = np.cos(psi), np.sin(psi)
    for i, (rx, ry, dz) in enumerate(offsets, start=1):
        rel = rec.eta_d[:, :, i, :3] - rec.eta[:, :, 0, :3]
        np.testing.assert_allclose(rel[..., 0], c * rx - s * ry, atol=1e-9)
        np.testing.assert_allclose(rel[..., 1], s * rx + c * ry, atol=1e-9)
        np.testing.assert_allclose(rel[..., 2], dz, atol=1e-9)
    late = rec.t >= 60.0
    err = rec.eta[:, late, 1:, :3] - rec.eta_d[:, late, 1:, :3]
    assert np.abs(err).max() < 0.1

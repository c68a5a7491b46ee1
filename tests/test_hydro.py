"""plant=hydro (MATH §2.6 Mode NL): the REMUS-100-class numbers, the linearising law as the plant's exact inverse,
equality with mode FL, actuator limits, the mismatch draw, controller.rbf=false, outputs and bad input."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from conftest import assert_user_error, run_cli, short_config
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from uuvgrukf.config import ChannelConfig, Config, ControllerConfig, CurrentConfig, EvaluateConfig, PlantConfig, load
from uuvgrukf.config.groups import PlantKind, ThrustHold
from uuvgrukf.estimators.base import Ideal
from uuvgrukf.kernels import hydro
from uuvgrukf.kernels.controller import ControllerParams, control_step
from uuvgrukf.kernels.kinematics import J
from uuvgrukf.sim.params import build_params, initial_state, mismatch_draw, nominal_episodes
from uuvgrukf.sim.rollout import RolloutInputs, rollout
from uuvgrukf.stages.evaluate import metrics_table, simulate


def composed(*overrides: str) -> Config:
    with initialize_config_module("uuvgrukf.conf", version_base="1.3"):
        return load(OmegaConf.to_container(compose("evaluate", overrides=list(overrides)), resolve=True))


HYDRO = composed("plant=hydro").plant  # the shipped defaults of conf/plant/hydro.yaml
TAU_MAX = HYDRO.tau_max


def ideal_cfg(duration_s: float, plant: PlantConfig, current: bool = True, episodes: int = 1, **groups) -> Config:
    cfg = short_config(duration_s, plant=plant, **groups)
    return replace(cfg, current=replace(CurrentConfig(), enabled=current),
                   evaluate=replace(EvaluateConfig(), estimators=["ideal"], episodes=episodes, progress=False))


def run(cfg: Config, episode_ids=None, n: int = 1, backend: str = "numpy"):
    p = build_params(cfg, nominal_episodes(cfg, n), episode_ids=episode_ids)
    eta0, eta_dot0 = initial_state(cfg, p)
    T, F = p.n_steps, p.n_vehicles - 1
    inputs = RolloutInputs(broadcast=np.zeros(T, bool), received=np.zeros((p.batch, T, F), bool))
    return rollout(p, Ideal(), eta0, eta_dot0, inputs, backend=backend)


def random_state(rng: np.random.Generator, shape=(4, 3)):
    eta = np.concatenate([rng.normal(0, 50, shape + (3,)), rng.uniform(-0.3, 0.3, shape + (1,)),
                          rng.uniform(-10, 10, shape + (1,))], -1)
    eta_dot = np.concatenate([rng.normal(0, 1.5, shape + (3,)), rng.normal(0, 0.1, shape + (2,))], -1)
    return eta, eta_dot


# --- the model ------------------------------------------------------------------------------------------------


def test_hydro_yaml_sets_every_plant_key_and_its_own_kind():
    from pathlib import Path

    import yaml

    conf = Path(__file__).resolve().parents[1] / "conf" / "plant"
    keys = {f.name for f in dataclasses.fields(PlantConfig)}
    for name in ("fl", "hydro"):
        assert set(yaml.safe_load((conf / f"{name}.yaml").read_text())) == keys, name
    assert HYDRO.kind is PlantKind.hydro and HYDRO.mismatch == 0.2 and HYDRO.hold is ThrustHold.tau
    assert HYDRO.damping == 0.0 and HYDRO.amplitude == 0.0  # the uncertainty is the mismatch, not MATH S2


@pytest.mark.kernel_free
def test_remus100_numbers_are_those_of_math_2_6():
    m = hydro.remus100()
    assert m.rigid[0] == pytest.approx(31.03, abs=0.01) and m.rigid[3] == pytest.approx(4.03, abs=0.01)
    np.testing.assert_allclose(m.mass, [31.87, 60.47, 60.47, 7.45, 7.45], atol=0.01)
    np.testing.assert_allclose(m.linear, [1.59, 3.02, 3.02, 10.8, 1.49], rtol=3e-3)  # MATH rounds d_q = 10.78
    assert m.restoring / 0.02 == pytest.approx(304.4, abs=0.1) and m.net_weight == 0.0
    np.testing.assert_allclose(m.quadratic, [6.11, 186.83, 29.04, 0.0, 23.91], atol=0.01)
    # the hull drag of remus100.py, the linear damping faded by exp(-3 U): with the 41 N limit 2.59 m/s
    assert top_speed(TAU_MAX)[0] == pytest.approx(2.59, abs=0.005)


def fossen_remus100(eta: np.ndarray, nu: np.ndarray) -> dict[str, np.ndarray]:
    """M, C(nu) nu, D(nu) nu and g(eta) of Fossen's remus100.py (Handbook 2021 §8.4.2) for one state, in 6 DOF
    (roll p = -r tan(theta) keeps phi = 0), written out here from the equations, not from the code under test:
    spheroid mass and Lamb's k-factors; C from omega x (M nu_1) and Kirchhoff's moments with the Munk moments
    kept (``munk=True``); D the low-speed diagonal with surge, sway, yaw faded by exp(-3 U_r), hull lift and
    drag without the induced drag (alpha = atan2(w, u)), and the strip integral of the cross-flow drag (20 001
    strips); g for W = B, CG 0.02 m below the CB (the origin)."""
    rho, L, Dm, g0 = 1026.0, 1.6, 0.19, 9.81
    a, b = L / 2, Dm / 2
    m = 4 / 3 * math.pi * rho * a * b * b
    Ix, Iy = 0.4 * m * b * b, 0.2 * m * (a * a + b * b)
    e = math.sqrt(1 - (b / a) ** 2)
    lg = math.log((1 + e) / (1 - e))
    al0 = 2 * (1 - e * e) / e**3 * (lg / 2 - e)
    be0 = 1 / e**2 - (1 - e * e) / (2 * e**3) * lg
    kp = e**4 * (be0 - al0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (be0 - al0)))
    M6 = np.array([m * (1 + al0 / (2 - al0)), m * (1 + be0 / (2 - be0)), m * (1 + be0 / (2 - be0)), 1.3 * Ix,
                   Iy * (1 + kp), Iy * (1 + kp)])
    u, v, w, q, r = nu
    p = -r * math.tan(eta[3])
    n1, n2 = np.array([u, v, w]), np.array([p, q, r])
    C6 = np.concatenate([np.cross(n2, M6[:3] * n1), np.cross(n1, M6[:3] * n1) + np.cross(n2, M6[3:] * n2)])
    W = m * g0
    Ur = math.sqrt(u * u + v * v + w * w)
    fade = math.exp(-3 * Ur)
    lin = np.array([M6[0] / 20 * fade, M6[1] / 20 * fade, M6[2] / 20, 2 * 0.8 * math.sqrt(0.02 * W / M6[4]) * M6[4],
                    M6[5] / 5 * fade])
    S = 0.7 * L * Dm
    AR = Dm * Dm / S
    CD0 = 0.42 * math.pi * b * b / S
    CLa = math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2))
    alpha = math.atan2(w, u)
    FD, FL = 0.5 * rho * Ur**2 * S * CD0, 0.5 * rho * Ur**2 * S * CLa * alpha
    x = np.linspace(-L / 2, L / 2, 20001)
    ucf = np.abs(v + x * r) * (v + x * r)
    kcf = 0.5 * rho * Dm * 1.198
    Dnu = lin * nu + np.array([math.cos(alpha) * FD - math.sin(alpha) * FL, kcf * np.trapezoid(ucf, x),
                               math.sin(alpha) * FD + math.cos(alpha) * FL, 0.0, kcf * np.trapezoid(x * ucf, x)])
    g = np.array([0.0, 0.0, 0.0, 0.02 * W * math.sin(eta[3]), 0.0])
    five = [0, 1, 2, 4, 5]
    return {"M": M6[five], "C": C6[five], "D": Dnu, "g": g, "roll_terms": np.cross(n2, M6[3:] * n2)[1:]}


def test_m_c_d_g_of_one_state_are_fossens_remus100_by_hand():
    """A known answer: one state (sideslip, heave, pitch and yaw rates, pitched down) against Fossen's equations
    evaluated in the test. What the 5-DOF model leaves out is named and bounded: the roll-inertia moments."""
    eta = np.array([3.0, -2.0, 15.0, -0.2, 0.7])
    nu = np.array([1.4, 0.25, -0.08, 0.02, 0.05])
    ref = fossen_remus100(eta, nu)
    model = hydro.remus100(munk=True)
    np.testing.assert_allclose(model.mass, ref["M"], rtol=1e-12)
    zero = np.zeros(5)
    g = hydro.hydro_forces(model, eta, zero)
    np.testing.assert_allclose(g, ref["g"], rtol=1e-12, atol=1e-14)
    C = hydro.coriolis(model, eta, nu)
    np.testing.assert_allclose(C[:3], ref["C"][:3], rtol=1e-12)  # the force rows, p included
    np.testing.assert_allclose(C[3:] + ref["roll_terms"], ref["C"][3:], rtol=1e-12)  # moments less roll inertia
    assert np.abs(ref["roll_terms"]).max() < 4e-3  # [N m]: what dropping roll costs at this state (p = 0.01)
    D = hydro.hydro_forces(model, eta, nu) - C - g
    np.testing.assert_allclose(D, ref["D"], rtol=1e-7, atol=1e-12)


def test_jdot_nu_is_the_time_derivative_of_J_along_a_motion():
    rng = np.random.default_rng(1)
    eta, eta_dot = random_state(rng)
    nu = hydro.to_body(eta, eta_dot)
    np.testing.assert_allclose(hydro.to_ned(eta, nu), eta_dot, atol=1e-12)
    h = 1e-6
    Jp, Jm = J(eta + h * eta_dot), J(eta - h * eta_dot)
    fd = np.einsum("...ij,...j->...i", (Jp - Jm) / (2 * h), nu)
    np.testing.assert_allclose(hydro.jdot_nu(eta, nu), fd, atol=1e-7)


def test_coriolis_with_munk_moments_does_no_work():
    rng = np.random.default_rng(2)
    nu = rng.normal(size=(6, 5))
    power = np.sum(nu * hydro.coriolis(hydro.remus100(munk=True), np.zeros_like(nu), nu), -1)
    np.testing.assert_allclose(power, 0.0, atol=1e-12)
    without = hydro.coriolis(hydro.remus100(), np.zeros_like(nu), nu)
    assert np.all(without[..., 3:] == 0.0)


def test_the_nominal_law_is_the_exact_inverse_of_the_nominal_plant():
    """tau from MATH Eq. 2 applied to Eq. 1 gives eta_ddot = u_lin (no current, true = nominal)."""
    rng = np.random.default_rng(3)
    eta, eta_dot = random_state(rng)
    u_lin = rng.normal(0, 0.5, eta.shape)
    nominal = hydro.remus100()
    p = hydro.HydroParams(nominal=nominal, true=hydro.mismatched(nominal, np.zeros(eta.shape[:-1] + (11,))),
                          tau_max=None, tau_rate_max=None, current=None)
    tau = hydro.linearising_tau(nominal, eta, eta_dot, u_lin)
    np.testing.assert_allclose(hydro.acceleration(p, eta, eta_dot, tau, 0.0), u_lin, atol=1e-12)


def test_limits_clip_per_dof_and_flag_what_they_cut():
    tau_max, rate = np.array([41.0, 10, 10, 2, 2]), np.array([10.0, 10, 10, 1, 1])
    cmd = np.array([[[50.0, 1, -12, 0.5, 0]], [[1.0, 1, 1, 0.5, 0]]])
    prev = np.array([[[45.0, 1, -8, 0.5, 0]], [[0.0, 1, 1, 0.5, 0]]])
    tau, sat = hydro.limit(cmd, prev, tau_max, None, 0.1)
    np.testing.assert_array_equal(tau[0, 0], [41.0, 1, -10, 0.5, 0])
    assert sat.tolist() == [[True], [False]]
    tau, sat = hydro.limit(cmd, prev, tau_max, rate, 0.1)
    np.testing.assert_array_equal(tau[1, 0], [1.0, 1, 1, 0.5, 0])  # |1 - 0| = 1 = rate * dt: not cut
    np.testing.assert_array_equal(tau[0, 0], [41.0, 1, -9, 0.5, 0])  # heave: -8 - rate * dt
    assert sat.tolist() == [[True], [False]]


# --- mode NL against mode FL ----------------------------------------------------------------------------------


def fl_and_hydro(duration_s: float):
    """The same §5.1 run on plant=fl with Delta = 0 and on plant=hydro with mismatch 0, no limits, no current
    and the law re-evaluated at every stage (hold=u_lin): the same system written two ways."""
    fl = ideal_cfg(duration_s, replace(PlantConfig(), damping=0.0, amplitude=0.0), current=False)
    nl = ideal_cfg(duration_s, PlantConfig(kind=PlantKind.hydro, damping=0.0, amplitude=0.0, hold=ThrustHold.u_lin),
                   current=False)
    return run(fl), run(nl)


@pytest.fixture(scope="module")
def fl_and_hydro_120():
    """fl_and_hydro(120.0), read by two tests."""
    return fl_and_hydro(120.0)


@pytest.mark.kernel_free
def test_hydro_with_no_mismatch_equals_fl_with_no_uncertainty_short(fl_and_hydro_120):
    a, b = fl_and_hydro_120
    np.testing.assert_allclose(b.eta, a.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.eta_dot, a.eta_dot, rtol=0, atol=1e-9)
    assert not b.saturated.any() and np.isnan(a.tau).all() and np.isfinite(b.tau).all()


@pytest.mark.slow
def test_hydro_with_no_mismatch_equals_fl_with_no_uncertainty_over_the_full_section_5_1_run():
    a, b = fl_and_hydro(1500.0)
    np.testing.assert_allclose(b.eta, a.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.eta_dot, a.eta_dot, rtol=0, atol=1e-9)


@pytest.mark.kernel_free
def test_the_lumped_delta_of_math_s2_adds_on_top_of_the_hydro_plant():
    """With plant.damping and plant.amplitude set, both modes add the same Delta: still one system."""
    fl = run(ideal_cfg(60.0, PlantConfig(), current=False))
    nl = run(ideal_cfg(60.0, PlantConfig(kind=PlantKind.hydro, hold=ThrustHold.u_lin), current=False))
    np.testing.assert_allclose(nl.eta, fl.eta, rtol=0, atol=1e-9)


@pytest.mark.kernel_free
def test_holding_tau_instead_of_u_lin_changes_the_run_by_about_a_centimetre(fl_and_hydro_120):
    a, _ = fl_and_hydro_120
    held = run(ideal_cfg(120.0, PlantConfig(kind=PlantKind.hydro, damping=0.0, amplitude=0.0), current=False))
    assert 1e-6 < np.abs(held.eta[..., :3] - a.eta[..., :3]).max() < 2e-2


def test_hydro_substeps_converge():
    cfg = ideal_cfg(40.0, HYDRO)
    # the compiled loop (equal to the numpy one: tests/test_backends.py::test_plants)
    one, ten = run(cfg, backend="numba"), run(replace(cfg, plant=replace(HYDRO, substeps=10)), backend="numba")
    assert np.abs(one.eta[..., :3] - ten.eta[..., :3]).max() < 1e-4


# --- limits and a far-away start ------------------------------------------------------------------------------


def top_speed(tau_max) -> tuple[float, float, float]:
    """The terminal speed each translational thrust limit allows alone against the model's forces (no current)."""
    from scipy.optimize import brentq

    m = hydro.remus100()

    def speed(j: int) -> float:
        def excess(s: float) -> float:
            nu = np.zeros(5)
            nu[j] = s
            return float(hydro.hydro_forces(m, np.zeros(5), nu)[j]) - tau_max[j]
        return brentq(excess, 0.0, 10.0, xtol=1e-12)

    return speed(0), speed(1), speed(2)


@pytest.mark.kernel_free
def test_a_far_away_follower_approaches_at_a_bounded_speed_and_tau_stays_within_its_limits():
    """Started 1e9 m away, mode FL reaches megametres per second; plant=hydro, with its thrust saturated, stays
    below the top speed the limits allow (surge 2.59 m/s, sway 0.46 m/s against the cross-flow drag, heave
    1.07 m/s with the defaults) and never applies more than tau_max."""
    base = ideal_cfg(60.0, replace(PlantConfig()), current=False)
    init = [list(f) for f in base.scenario.followers_init]
    init[0][:3] = [-1e9, 3e8, 1e8]
    far = replace(base, scenario=replace(base.scenario, followers_init=init))
    fl = run(far)
    assert np.linalg.norm(fl.eta_dot[0, :, 1, :3], axis=-1).max() > 1e6
    nl = run(replace(far, plant=replace(HYDRO, mismatch=0.4)))
    tau_max = np.array(HYDRO.tau_max)
    assert np.all(np.abs(nl.tau) <= tau_max)
    assert nl.saturated[0, :, 1].mean() > 0.9 and not nl.saturated[0, -100:, 0].any()  # the leader is fine
    nu = hydro.to_body(nl.eta[0, :, 1], nl.eta_dot[0, :, 1])
    u_top, v_top, w_top = top_speed(HYDRO.tau_max)
    speed = np.linalg.norm(nl.eta_dot[0, :, 1, :3], axis=-1)
    assert speed.max() < math.sqrt(u_top**2 + v_top**2 + w_top**2)
    assert np.abs(nu[:, 1]).max() < v_top and np.abs(nu[:, 2]).max() < w_top
    assert np.abs(nu[:, 0]).max() < 1.1 * u_top  # the sway-yaw Coriolis force adds a little surge


@pytest.mark.kernel_free
def test_a_rate_limit_bounds_the_change_of_tau_per_period():
    rate = [20.0, 5.0, 5.0, 1.0, 1.0]
    rec = run(ideal_cfg(30.0, replace(HYDRO, tau_rate_max=rate)))
    step = np.abs(np.diff(rec.tau, axis=1))
    assert np.all(step <= np.array(rate) * 0.1 + 1e-12) and rec.saturated[:, :50].any()


# --- the mismatch draw ----------------------------------------------------------------------------------------


def test_mismatch_draw_is_reproducible_bounded_per_episode_and_independent_of_the_channel():
    cfg = replace(Config(), plant=replace(HYDRO, mismatch=0.3))
    a = mismatch_draw(cfg, range(6), 3)
    assert a.shape == (6, 3, hydro.N_DELTA) and np.abs(a).max() <= 0.3 and np.abs(a).max() > 0.2
    np.testing.assert_array_equal(a, mismatch_draw(cfg, range(6), 3))
    np.testing.assert_array_equal(a[4:], mismatch_draw(cfg, range(4, 6), 3))  # a chunk draws the same
    np.testing.assert_array_equal(a[:, :1], mismatch_draw(cfg, range(6), 1))  # the leader whatever N
    assert not np.array_equal(a, mismatch_draw(replace(cfg, seed=1), range(6), 3))
    lossy = replace(cfg, channel=replace(ChannelConfig(), loss_rate=0.5))
    for other in (lossy, replace(cfg, channel=ChannelConfig(loss_rate=0.0))):
        p, q = (build_params(c, nominal_episodes(c, 6)).plant.hydro.true for c in (cfg, other))
        np.testing.assert_array_equal(p.added, q.added)
        np.testing.assert_array_equal(p.linear, q.linear)
    zero = mismatch_draw(replace(cfg, plant=replace(HYDRO, mismatch=0.0)), range(2), 3)
    assert not zero.any()


def test_changing_the_loss_rate_leaves_the_plants_and_the_leader_unchanged():
    """The mismatch stream is its own: the leader (which never listens to the link) flies the same plant, and
    every estimator row of an episode shares that episode's draw."""
    cfg = replace(ideal_cfg(20.0, HYDRO, episodes=3), evaluate=replace(EvaluateConfig(), estimators=["hold", "kf"],
                                                                      episodes=3, progress=False))
    a, _, _ = simulate(cfg, show_progress=False)
    b, _, _ = simulate(replace(cfg, channel=replace(ChannelConfig(), loss_rate=0.6)), show_progress=False)
    np.testing.assert_array_equal(a.eta[:, :, 0], b.eta[:, :, 0])
    np.testing.assert_array_equal(a.eta[:3, :, 0], a.eta[3:, :, 0])  # hold and kf rows: the same leader
    assert not np.array_equal(a.eta[0, -1, 0], a.eta[1, -1, 0])  # episodes draw different plants


@pytest.mark.kernel_free
def test_an_episode_alone_equals_the_same_episode_in_a_batch():
    cfg = ideal_cfg(20.0, HYDRO)
    batch = run(cfg, n=4)
    alone = run(cfg, episode_ids=[2])
    np.testing.assert_allclose(alone.eta[0], batch.eta[2], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(alone.tau[0], batch.tau[2])


# --- the controller ablation ----------------------------------------------------------------------------------


def test_rbf_false_leaves_out_the_compensation_and_the_adaptation():
    c = ControllerConfig()
    kw = dict(c1=c.c1, k=c.k, h=c.h, beta=c.beta, phi=c.phi, switching="sat", centres=np.array(c.centres),
              width=c.width, gamma=c.gamma, sigma=0.0, dt=0.1, w0=0.5)
    on, off = ControllerParams(**kw), ControllerParams(**kw, rbf=False)
    rng = np.random.default_rng(4)
    eta, eta_dot = rng.normal(size=(2, 1, 2, 5))
    zero = np.zeros_like(eta)
    W = np.full((1, 2, 5, 5), 0.5)
    u_on, W_on = control_step(on, W, eta.copy(), eta_dot, zero, zero, zero)
    u_off, W_off = control_step(off, W, eta.copy(), eta_dot, zero, zero, zero)
    assert W_off is W and not np.array_equal(W_on, W)
    e1 = eta.copy()
    e1[..., 3:] = (e1[..., 3:] + np.pi) % (2 * np.pi) - np.pi
    h = np.exp(-((e1[..., None] - on.centres) ** 2 + (eta_dot[..., None] - on.centres) ** 2) / (2 * on.width**2))
    np.testing.assert_allclose(u_on, u_off - np.einsum("...jm,...jm->...j", W, h), atol=1e-12)


def test_without_the_rbf_term_the_mismatched_plant_tracks_worse():
    on = ideal_cfg(150.0, HYDRO, episodes=2)
    off = replace(on, controller=replace(ControllerConfig(), rbf=False))
    err = {}
    for name, cfg in (("on", on), ("off", off)):
        rec, names, E = simulate(cfg, show_progress=False)
        table = metrics_table(cfg, rec, names, E)
        err[name] = table[table.quantity.isin(["x", "y", "z"])]["max_abs_after"].max()
    assert err["on"] < 0.05 < err["off"]


# --- outputs and bad input through the CLI --------------------------------------------------------------------


def test_evaluate_records_tau_saturation_and_the_saturated_fraction(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "plant=hydro", "evaluate.estimators=[ideal,kf]",
                   f"hydra.run.dir={run_dir}", "evaluate.progress=false", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    ts = pd.read_parquet(run_dir / "timeseries.parquet")
    tau = ts[["tau_surge", "tau_sway", "tau_heave", "tau_pitch", "tau_yaw"]].to_numpy()
    assert np.isfinite(tau).all() and np.all(np.abs(tau) <= np.array(TAU_MAX))
    assert ts["saturated"].dtype == bool and ts["saturated"].any()  # the initial transient saturates
    m = pd.read_parquet(run_dir / "metrics.parquet")
    frac = m.groupby(["estimator", "episode", "vehicle"], observed=True)["saturated_fraction"].first()
    assert ((frac > 0) & (frac < 0.5)).all()
    by_row = ts.groupby(["estimator", "episode", "vehicle"], observed=True)["saturated"].mean()  # episode 0 saved
    saved = frac.xs(0, level="episode")
    np.testing.assert_allclose(saved.to_numpy(), by_row.xs(0, level="episode").loc[saved.index].to_numpy())
    summary = json.loads((run_dir / "summary.json").read_text())
    leader = summary["leader"]["saturated_fraction"]
    assert leader["n"] == 2 and 0.0 <= leader["mean"] < 0.5  # the leader starts on its plan: little saturation
    assert summary["comparison"]["kf"]["saturated_fraction"]["mean"] > 0


@pytest.mark.parametrize(("overrides", "needle"), [
    (["plant=hydro", "plant.tau_max=[-1,10,10,2,2]"], "plant.tau_max"),
    (["plant=hydro", "plant.mismatch=1.0"], "plant.mismatch"),
    (["plant=warp"], "plant"),
    (["plant.mismatch=0.2"], "plant.mismatch"),  # plant=fl has no mismatch
])
@pytest.mark.kernel_free
def test_bad_plant_input_is_one_error_line_naming_the_key(tmp_path, overrides, needle):
    run_dir = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[ideal]", f"hydra.run.dir={run_dir}",
                   *overrides, cwd=tmp_path)
    assert_user_error(proc, needle)
    assert not run_dir.exists()


# --- the two backends under hold: equal at first, apart later (issue 17) --------------------------------------


def hold_runs(duration_s: float, perturb: float | None = None):
    """plant=hydro, ``hold``, the paper's loss: (numba, numpy), and numpy with the initial state scaled by
    1 + ``perturb`` where given."""
    from uuvgrukf.config import SimBackend
    from uuvgrukf.stages import evaluate

    pytest.importorskip("numba")
    cfg = replace(short_config(duration_s, plant=HYDRO),
                  evaluate=replace(EvaluateConfig(), estimators=["hold"], episodes=1, progress=False))
    out = [evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=b)), show_progress=False)[0]
           for b in (SimBackend.numba, SimBackend.numpy)]
    if perturb is None:
        return out
    original = evaluate.initial_state
    try:
        evaluate.initial_state = lambda c, p: tuple(x * (1 + perturb) for x in original(c, p))
        out.append(evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numpy)),
                                     show_progress=False)[0])
    finally:
        evaluate.initial_state = original
    return out


def test_under_hold_the_backends_agree_over_the_first_90_s():
    fast, ref = hold_runs(90.0)
    np.testing.assert_allclose(fast.eta, ref.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.tau, ref.tau, rtol=0, atol=1e-9)
    assert ref.saturated.any()  # the loop does saturate: agreement is not for want of the limits


@pytest.mark.slow
def test_under_hold_the_backends_agree_over_the_full_run_as_the_damped_loop_forgets_rounding():
    """Over the full 1500 s (saturated a quarter of the time): numba equals numpy to rounding, and the numpy
    reference alone, started 1e-12 apart, stays that close: with Fossen's cross-flow and lift damping the hold
    loop does not amplify rounding (before it, the two backends ended metres apart, issue 17)."""
    fast, ref, moved = hold_runs(1500.0, perturb=1e-12)

    def spread(a, b) -> float:
        return float(np.abs(a.eta[0, :, 1:, :3] - b.eta[0, :, 1:, :3]).max())

    assert ref.saturated[0, :, 1:].mean() > 0.1
    assert spread(fast, ref) < 1e-9 and spread(moved, ref) < 1e-9

"""Currents that change (issue 23): the Gauss-Markov process against its closed forms, the depth profile, the
current each vehicle felt, per-episode streams (chunked = one batch), the paper's current unchanged, the model
card's current and the out-of-distribution check, the report's section, and bad input refused naming the key."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import assert_user_error, run_cli, short_config

from uuvgrukf.config import (
    ChannelConfig,
    CurrentConfig,
    EvaluateConfig,
    FormationConfig,
    GenerateConfig,
    PathsConfig,
    SimBackend,
    load,
    to_dict,
    validate,
)
from uuvgrukf.config.groups import GaussMarkovConfig, PlantConfig, PlantKind
from uuvgrukf.errors import UserError
from uuvgrukf.kernels import current as K
from uuvgrukf.kernels.hydro import _current_body
from uuvgrukf.sim.params import build_params, current_processes, nominal_episodes

GAINS = np.array([0.05, 0.2, 0.2])
GM = GaussMarkovConfig


def gm_current(**kw) -> CurrentConfig:
    """A Gauss-Markov current in every component (fast enough to move within a short test run)."""
    base = {"speed": GM(0.3, 0.02, 0.02, 0.0, 0.6), "direction_deg": GM(30.0, 3.0, 0.01, -60.0, 120.0),
            "vertical_deg": GM(0.0, 0.2, 0.02, -3.0, 3.0), "variation": 0.0}
    return CurrentConfig(**(base | kw))


def sim_config(duration: float = 20.0, episodes: int = 3, **groups):
    cfg = short_config(duration, evaluate=replace(EvaluateConfig(), episodes=episodes, estimators=["kf"],
                                                  progress=False, save_timeseries=episodes), **groups)
    cfg = replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numpy))
    validate(cfg)
    return cfg


# ---------------------------------------------------------------- the process against its closed forms

def test_stationary_mean_std_and_autocorrelation_at_the_correlation_time():
    """400 chains x 4000 steps of three processes: the sample mean, the standard deviation sigma / sqrt(2 mu) and
    the autocorrelation at lag 1 / mu (e^-1) within 4 of their Monte-Carlo standard errors (AR(1) with
    a = e^(-mu dt): the mean's variance s^2 (1 + a) / ((1 - a) n), the variance's 2 s^4 (1 + a^2) / ((1 - a^2) n),
    Bartlett's for the lag-L autocorrelation); bounds 10 standard deviations away never bite."""
    dt, E, T = 0.5, 400, 4000
    mean, sigma, mu = np.array([0.3, 30.0, -1.0]), np.array([0.004, 1.2, 0.1]), np.array([0.01, 0.02, 0.05])
    s = sigma / np.sqrt(2 * mu)
    xi = np.random.default_rng(5).standard_normal((E, T + 1, 3))
    x = K.gauss_markov(xi, np.broadcast_to(mean, (E, 3)), sigma, mu, mean - 10 * s, mean + 10 * s, dt)
    n = E * (T + 1)
    a = np.exp(-mu * dt)
    se_mean = s * np.sqrt((1 + a) / ((1 - a) * n))
    assert np.all(np.abs(x.mean((0, 1)) - mean) < 4 * se_mean), (x.mean((0, 1)), mean, se_mean)
    var = x.var((0, 1))
    se_var = s**2 * np.sqrt(2 * (1 + a**2) / ((1 - a**2) * n))
    assert np.all(np.abs(var - s**2) < 4 * se_var), (np.sqrt(var), s)
    for c in range(3):
        lag = round(1 / (mu[c] * dt))  # 1 / mu in steps
        d = x[..., c] - mean[c]
        rho = (d[:, lag:] * d[:, :-lag]).mean() / s[c] ** 2
        aa = a[c]
        bartlett = ((1 + aa**2) * (1 - aa ** (2 * lag)) / (1 - aa**2) - 2 * lag * aa ** (2 * lag)) / (E * (T + 1 - lag))
        assert abs(rho - math.exp(-1)) < 4 * math.sqrt(bartlett) + 4 * se_var[c] / s[c] ** 2, (c, rho)


def test_one_step_is_the_exact_discretisation_and_mu_zero_is_a_random_walk():
    dt, mean, sigma, mu = 0.1, 2.0, 0.3, 0.05
    xi = np.array([[[0.5], [-1.2], [0.7]]])  # (1, 3, 1): the stationary start, then two steps
    x = K.gauss_markov(xi, np.array([[mean]]), np.array([sigma]), np.array([mu]), np.array([[-9.0]]),
                       np.array([[9.0]]), dt)[0, :, 0]
    a = math.exp(-mu * dt)
    assert x[0] == pytest.approx(mean + sigma / math.sqrt(2 * mu) * 0.5, rel=1e-15)
    step = sigma * math.sqrt((1 - math.exp(-2 * mu * dt)) / (2 * mu))
    assert x[1] == pytest.approx(mean + a * (x[0] - mean) + step * -1.2, rel=1e-14)
    assert x[2] == pytest.approx(mean + a * (x[1] - mean) + step * 0.7, rel=1e-14)
    # mu = 0: starts at the mean, variance sigma^2 k dt after k steps
    E, T = 4000, 200
    w = K.gauss_markov(np.random.default_rng(1).standard_normal((E, T + 1, 1)), np.zeros((E, 1)), np.array([sigma]),
                       np.zeros(1), np.full((E, 1), -1e9), np.full((E, 1), 1e9), dt)[..., 0]
    assert not w[:, 0].any()
    expected = sigma**2 * T * dt
    assert abs(w[:, -1].var() - expected) < 4 * expected * math.sqrt(2 / E)


def test_the_bounds_hold():
    """Bounds at half a standard deviation: every value within them, both bounds reached."""
    E, T = 50, 3000
    x = K.gauss_markov(np.random.default_rng(2).standard_normal((E, T + 1, 1)), np.full((E, 1), 0.3),
                       np.array([0.02]), np.array([0.02]), np.full((E, 1), 0.25), np.full((E, 1), 0.35), 0.5)
    assert x.min() == 0.25 and x.max() == 0.35
    assert 0.05 < (x == 0.25).mean() < 0.5 and 0.05 < (x == 0.35).mean() < 0.5


# ---------------------------------------------------------------- the depth profile

ZERO_BELOW_20 = [[10.0, 1.0], [20.0, 0.0]]  # full speed down to 10 m, none below 20 m, linear between


def test_profile_factor_and_slope_by_hand():
    p = np.asarray(ZERO_BELOW_20).T
    f, df = K.profile_factor(p, np.array([-3.0, 5.0, 10.0, 12.5, 15.0, 20.0, 30.0]))
    np.testing.assert_allclose(f, [1.0, 1.0, 1.0, 0.75, 0.5, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(df, [0.0, 0.0, 0.0, -0.1, -0.1, 0.0, 0.0], atol=1e-15)
    f1, df1 = K.profile_factor(np.array([[40.0], [0.4]]), np.array([0.0, 99.0]))
    assert f1.tolist() == [0.4, 0.4] and not df1.any()


def test_a_vehicle_below_the_profile_feels_no_current_one_above_it_the_full_one():
    """Factor 0 below 20 m: the disturbance (MATH §2.6) at 30 m is exactly zero, at 10 m the profile-free one."""
    eta = np.zeros((1, 2, 5))
    eta[0, :, 2] = [10.0, 30.0]
    eta[0, :, 3:] = [[0.1, 0.7], [-0.2, 2.0]]
    p = K.make_current(np.array([0.3]), np.array([0.5]), np.array([0.1]), 0.2, 0.01, GAINS,
                       profile=np.asarray(ZERO_BELOW_20).T)
    free = replace(p, profile=None)
    d = K.disturbance(p, eta, 42.0)
    np.testing.assert_array_equal(d[0, 0], K.disturbance(free, eta, 42.0)[0, 0])
    assert not d[0, 1].any() and np.abs(d[0, 0, :3]).max() > 0.005


def test_in_the_loop_a_follower_at_30_m_feels_nothing_the_leader_at_10_m_everything():
    """A follower flown 20 m below the leader under the zero-below-20-m profile: the time series' current is zero
    at every step it is below 20 m, and the leader's is the profile-free current (it stays above 10 m)."""
    formation = FormationConfig(offsets=[[-8.66, -5.0, 0.0], [-8.66, 5.0, 20.0]])
    scen = short_config(20.0).scenario
    scen = replace(scen, start=[0.0, 0.0, 5.0, 0.0], dive_rate=0.0,
                   followers_init=[[-8.66, -5.0, 5.0, 0.0, 0.0, 1.5], [-8.66, 5.0, 25.0, 0.0, 0.0, 1.5]])
    cfg = sim_config(20.0, 1, current=gm_current(profile=ZERO_BELOW_20), formation=formation, scenario=scen)
    from uuvgrukf.stages import evaluate

    rec = evaluate.simulate(cfg, show_progress=False)[0]
    ts = evaluate.timeseries_table(rec, ["kf"], 1, 1)
    deep = ts[(ts.vehicle == 2) & (ts.z > 20.0)]
    assert len(deep) == len(ts[ts.vehicle == 2]) and not deep[["current_n", "current_e", "current_d"]].any().any()
    lead = ts[ts.vehicle == 0]
    assert lead.z.max() < 10.0
    free = build_params(replace(cfg, current=gm_current()), nominal_episodes(cfg, 1)).plant.current
    np.testing.assert_array_equal(lead[["current_n", "current_e", "current_d"]].to_numpy(),
                                  free.table[0, : cfg.scenario.n_steps])


def test_the_hydro_current_rate_follows_the_vehicle_through_the_profile():
    """nu_c_dot of a vehicle moving down through the profile (no rotation) is the time derivative of
    nu_c = J1^T f(z(t)) V(t) along its path: the f'(z) z_dot V term (plant=hydro, MATH Eq. 4-5)."""
    p = K.make_current(np.array([0.3]), np.array([0.5]), np.array([0.1]), 0.2, 0.05, GAINS,
                       profile=np.asarray(ZERO_BELOW_20).T)
    z_dot, t0, h = 0.4, 30.0, 1e-4

    def state(t):
        eta = np.array([[[0.0, 0.0, 12.0 + z_dot * (t - t0), 0.2, 0.9]]])
        eta_dot = np.array([[[1.0, 0.3, z_dot, 0.0, 0.0]]])
        return eta, eta_dot

    eta, eta_dot = state(t0)
    nu = np.array([[[1.0, 0.0, 0.0, 0.0, 0.0]]])
    _, rate = _current_body(p, eta, eta_dot, nu, t0)
    (a, _), (b, _) = (_current_body(p, *state(t), nu, t) for t in (t0 + h, t0 - h))
    np.testing.assert_allclose(rate, (a - b) / (2 * h), rtol=1e-6, atol=1e-12)


# ---------------------------------------------------------------- the paper's current, unchanged

def _paper_disturbance(p, eta, t):
    """``current.disturbance`` as it was before issue 23 (written out)."""
    vc = (1.0 + p.variation * math.sin(p.frequency * t)) * p.base
    vx, vy, vz = (vc[:, None, i] for i in range(3))
    th, ps = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    a = cp * vx + sp * vy
    vb = cp * vy - sp * vx
    ub = ct * a - st * vz
    wb = st * a + ct * vz
    ub, vb, wb = p.gains[0] * ub, p.gains[1] * vb, p.gains[2] * wb
    a = ct * ub + st * wb
    out = np.zeros(eta.shape)
    out[..., 0] = cp * a - sp * vb
    out[..., 1] = sp * a + cp * vb
    out[..., 2] = ct * wb - st * ub
    return out


@pytest.mark.parametrize("plant", ["fl", "hydro"])
def test_the_paper_current_gives_the_numbers_it_gave_bit_for_bit(monkeypatch, plant):
    """The loop with current=paper equals, exactly, the loop with the pre-issue current written out (the plant's
    disturbance, mode FL; the current's body-frame rate, mode NL)."""
    from uuvgrukf.kernels import hydro
    from uuvgrukf.kernels import plant as plant_module
    from uuvgrukf.stages import evaluate

    groups = {} if plant == "fl" else {"plant": PlantConfig(kind=PlantKind.hydro, damping=0.0, amplitude=0.0,
                                                            mismatch=0.2)}
    cfg = sim_config(10.0, 2, channel=ChannelConfig(loss_rate=0.3), **groups)
    now = evaluate.simulate(cfg, show_progress=False)[0]

    def old_body(p, eta, eta_dot, nu, t):
        vc = ((1.0 + p.variation * math.sin(p.frequency * t)) * p.base)[:, None]
        rate = (p.variation * p.frequency * math.cos(p.frequency * t)) * p.base[:, None]
        th, ps = eta[..., 3], eta[..., 4]
        c = hydro._rotate_back(th, ps, vc[..., 0], vc[..., 1], vc[..., 2])
        dc = hydro._rotate_back(th, ps, rate[..., 0], rate[..., 1], rate[..., 2])
        wc = hydro._cross(hydro._omega(eta, nu), c)
        return np.stack(c, -1), np.stack([dc[i] - wc[i] for i in range(3)], -1)

    monkeypatch.setattr(plant_module, "disturbance", _paper_disturbance)
    monkeypatch.setattr(hydro, "_current_body", old_body)
    before = evaluate.simulate(cfg, show_progress=False)[0]
    for name in ("eta", "eta_dot", "u_lin", "hat", "tau"):
        np.testing.assert_array_equal(getattr(now, name), getattr(before, name), err_msg=name)


def test_the_paper_current_at_every_vehicle_is_the_sine_times_the_mean():
    from uuvgrukf.stages import evaluate

    cfg = sim_config(10.0, 1)
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    t = np.arange(cfg.scenario.n_steps) * cfg.scenario.dt
    V = 0.3 * (1 + 0.2 * np.sin(0.01 * t))[:, None] * np.array([math.cos(math.pi / 6), 0.5, 0.0])
    np.testing.assert_allclose(rec.current[0], np.broadcast_to(V[:, None], (len(t), 3, 3)), rtol=0, atol=1e-15)


# ---------------------------------------------------------------- per-episode streams

def test_each_episode_draws_its_own_current_whatever_the_chunk():
    cfg = sim_config(20.0, 4, current=gm_current())
    whole = current_processes(cfg, nominal_episodes(cfg, 4), range(4))
    part = current_processes(cfg, nominal_episodes(cfg, 2), range(2, 4))
    np.testing.assert_array_equal(part, whole[2:])
    assert not np.array_equal(whole[0], whole[1])  # episodes differ
    other = current_processes(replace(cfg, seed=1), nominal_episodes(cfg, 4), range(4))
    assert not np.array_equal(other, whole)
    # the loss masks (the channel's own stream) do not change with the current
    from uuvgrukf.stages.evaluate import draw_channel

    np.testing.assert_array_equal(draw_channel(cfg, 4, 2)[1], draw_channel(replace(cfg, current=CurrentConfig()),
                                                                          4, 2)[1])


def test_chunked_equals_one_batch_under_a_gauss_markov_current_with_a_profile():
    from uuvgrukf.stages import evaluate

    cfg = sim_config(15.0, 3, current=gm_current(profile=[[9.0, 1.0], [13.0, 0.3]]),
                     channel=ChannelConfig(loss_rate=0.3))
    whole = evaluate.simulate(cfg, show_progress=False)[0]
    chunk = evaluate.simulate(cfg, show_progress=False, episodes=range(1, 3))[0]
    for name in ("eta", "hat", "current"):
        np.testing.assert_array_equal(getattr(chunk, name), getattr(whole, name)[1:], err_msg=name)


def test_the_direction_bounds_move_with_an_episode_drawn_direction():
    cfg = sim_config(20.0, 1, current=gm_current(direction_deg=GM(30.0, 20.0, 0.01, 20.0, 40.0),
                                                 speed=GM(0.3, 0.0, 0.02, 0.0, 0.6)))
    ep = nominal_episodes(cfg, 2)
    ep = replace(ep, current_direction=np.radians([30.0, 200.0]), current_speed=np.array([0.3, 0.1]))
    x = current_processes(cfg, ep, range(2))
    d = np.degrees(x[..., 1])
    assert d[0].min() >= 20.0 - 1e-9 and d[0].max() <= 40.0 + 1e-9
    assert d[1].min() >= 190.0 - 1e-9 and d[1].max() <= 210.0 + 1e-9 and np.ptp(d[1]) > 5.0
    assert np.all(x[1, :, 0] == 0.1)  # sigma 0: the drawn mean speed at every step, not the configured one


# ---------------------------------------------------------------- generate, the model card, out of distribution

@pytest.fixture(scope="module")
def gm_dataset(tmp_path_factory):
    from uuvgrukf.dataset import read_dataset
    from uuvgrukf.stages.generate import run_generate

    root = tmp_path_factory.mktemp("gm")
    cfg = sim_config(30.0, 2, current=gm_current(), generate=replace(GenerateConfig(), episodes=5),
                     paths=PathsConfig(dataset=str(root / "leader.parquet"), model=str(root / "gru.pt")))
    run_generate(cfg)
    return cfg, read_dataset(cfg.paths.dataset)


def test_generate_records_the_current_each_leader_felt_and_the_card_its_model(gm_dataset):
    from uuvgrukf.stages.coverage import current_card

    _, ds = gm_dataset
    table = ds.episodes.set_index("episode")
    assert (table["current_speed_min"] <= table["current_speed_max"]).all()
    assert (table["current_direction_swing_deg"] > 0).all()
    card = current_card(ds, [1, 2, 3])
    assert card["model"] == "gauss_markov" and card["config"]["speed"]["sigma"] == 0.02
    assert card["generate_current_speed"] == [0.0, 0.5]
    fitted = table.loc[[1, 2, 3]]
    lo, hi = card["at_leader"]["speed_mps"]
    assert lo == fitted["current_speed_min"].min() and hi == fitted["current_speed_max"].max()
    assert card["at_leader"]["direction_swing_deg"] == fitted["current_direction_swing_deg"].max()


def test_a_current_outside_the_cards_is_out_of_distribution(gm_dataset, tmp_path):
    """evaluate's check (stages.coverage.training_coverage) against the card of a GRU trained on the dataset: its
    a steady current within its speeds is inside (a few mm/s of vertical current it did not meet too); a faster one
    is not, nor a swinging one against a paper-current card; a card without the record says so."""
    from types import SimpleNamespace

    from uuvgrukf.config import Features
    from uuvgrukf.stages.coverage import current_card, current_coverage, current_summary, training_coverage

    cfg, ds = gm_dataset
    card = current_card(ds, ds.episode_ids())
    steady = replace(cfg, current=replace(cfg.current, speed=0.2, direction_deg=10.0, vertical_deg=-1.0))
    got = current_summary(steady)
    assert got["model"] == "paper" and got["at_leader"]["down_mps"][0] < card["at_leader"]["down_mps"][0]
    assert current_coverage(card, got) == []
    fast = replace(cfg, current=replace(cfg.current, speed=GM(2.0, 0.0, 0.0, 0.0, 3.0)))
    lines = current_coverage(card, current_summary(fast))  # a faster current: its vertical part is larger too
    assert any("current speed at the leader = [2, 2] m/s" in s and "gauss_markov" in s for s in lines), lines
    paper_card = {**card, "model": "paper", "at_leader": {**card["at_leader"], "direction_swing_deg": 0.0}}
    assert any("swing" in s for s in current_coverage(paper_card, current_summary(cfg)))
    (old,) = current_coverage(None, current_summary(cfg))
    assert "records no training current" in old
    assert current_coverage(None, current_summary(replace(cfg, current=CurrentConfig()))) == []
    # through the check evaluate runs, with the card beside the checkpoint
    model = tmp_path / "gru.pt"
    model.with_suffix(".json").write_text(json.dumps({"current": card}))
    ranges = {"speed": [0.0, 10.0], "yaw_rate": [-1.0, 1.0], "dive_rate": [-1.0, 1.0], "depth": [0.0, 1e3]}
    predictor = SimpleNamespace(ranges=ranges, features=Features.increment, input_noise=None)
    assert training_coverage(replace(fast, paths=PathsConfig(model=str(model))), predictor) == lines


def test_generate_refuses_a_mean_speed_range_outside_the_process_bounds(gm_dataset):
    from uuvgrukf.stages.generate import run_generate

    cfg, _ = gm_dataset
    bad = replace(cfg, generate=replace(cfg.generate, current_speed=[0.0, 0.9]))
    with pytest.raises(UserError, match=r"generate\.current_speed.*current\.speed\.max"):
        run_generate(bad)


# ---------------------------------------------------------------- the report

def test_the_report_shows_the_current_the_run_flew(tmp_path):
    run = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "scenario.duration_s=30", "current=gauss_markov",
                   "current.profile=[[10,1.0],[14,0.2]]", "evaluate.estimators=[kf]", "sim.backend=numpy",
                   "evaluate.episodes=1", f"hydra.run.dir={run}", "evaluate.progress=false", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["current"]["model"] == "gauss_markov" and summary["current"]["profile"] == [[10, 1.0], [14, 0.2]]
    assert run_cli("report", str(run), cwd=tmp_path).returncode == 0
    md = (run / "report" / "report.md").read_text()
    assert "## The current" in md and "(figures/current.png)" in md and "14: 0.2" in md
    assert (run / "report" / "figures" / "current.png").stat().st_size > 10_000


# ---------------------------------------------------------------- bad input

def _load(current: dict):
    return load(to_dict(short_config(20.0)) | {"current": current})


PAPER = to_dict(CurrentConfig())
PROCESS = {"mean": 0.3, "sigma": 0.01, "mu": 0.01, "min": 0.0, "max": 0.6}


@pytest.mark.parametrize(("current", "key"), [
    (PAPER | {"speed": PROCESS | {"sigma": -0.1}}, "current.speed.sigma"),
    (PAPER | {"direction_deg": PROCESS | {"mean": 30.0, "min": 0.0, "max": 90.0, "mu": -1.0}},
     "current.direction_deg.mu"),
    (PAPER | {"vertical_deg": PROCESS | {"mean": 0.0, "min": 2.0, "max": -2.0}}, "current.vertical_deg.min"),
    (PAPER | {"speed": PROCESS | {"mean": 0.9}}, "current.speed.mean"),
    (PAPER | {"speed": PROCESS | {"min": -0.1}}, "current.speed.min"),
    (PAPER | {"speed": PROCESS | {"rate": 1.0}}, "current.speed.rate"),
    (PAPER | {"profile": [[20.0, 1.0], [10.0, 0.5]]}, "current.profile"),
    (PAPER | {"profile": []}, "current.profile"),
    (PAPER | {"profile": [[10.0, 1.0, 3.0]]}, "current.profile"),
    (PAPER | {"profile": [[10.0, -1.0]]}, "current.profile"),
])
def test_bad_current_is_refused_naming_the_key(current, key):
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        _load(current)


def test_gauss_markov_config_loads_and_says_its_model():
    cfg = _load(PAPER | {"speed": PROCESS, "profile": [[5.0, 1.0]]})
    assert cfg.current.model == "gauss_markov" and cfg.current.mean("speed") == 0.3
    assert _load(PAPER).current.model == "paper"


def test_bad_input_on_the_command_line_is_one_error_line_and_leaves_nothing(tmp_path):
    run = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "current=gauss_markov", "current.speed.sigma=-1",
                   f"hydra.run.dir={run}", cwd=tmp_path)
    assert_user_error(proc, "current.speed.sigma")
    assert not run.exists()

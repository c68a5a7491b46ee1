"""The numba backend equals the numpy reference (issue 13): every estimator, scenario kind, channel kind, plant,
switching function, with positioning noise, coasting, both KF transitions, any thread count and a 600-s run;
metrics and time series within 1e-12 relative to each array's own scale (per component: the largest magnitude
the reference reaches over rows and steps), so that a value crossing zero is held to 1e-12 of its component's
scale rather than of itself; an array whose scale is below 1e-3 (a quantity that is nearly zero throughout) is held
to 1e-15 absolute. The applied thrust tau is computed as M u_lin + C + D + g and then clipped: it is held to 1e-12
of the scale of M u_lin, the force it is the clipped difference of (up to 5000 N behind a 41 N limit), not of its
clipped value. A difference names the first quantity, row and step that differ.

Short durations keep the suite fast; every configuration below shares one compiled specialisation of the kernel
(compiled once per machine, then loaded from numba's cache).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.conftest import short_config
from uuvgrukf.config import (
    ChannelConfig,
    ChannelKind,
    Config,
    CurrentConfig,
    EvaluateConfig,
    HoldRates,
    LeaderMode,
    ScenarioKind,
    SimBackend,
    Switching,
    Transition,
)
from uuvgrukf.config.checks import validate
from uuvgrukf.config.groups import GaussMarkovConfig, PlantConfig, PlantKind, ThrustHold
from uuvgrukf.stages import evaluate

pytest.importorskip("numba")

RTOL, FLOOR = 1e-12, 1e-3  # relative tolerance; the scale below which an array is held to RTOL * FLOOR absolute
RECORDED = ("eta", "eta_dot", "eta_d", "eta_dot_d", "u_lin", "hat", "tau", "saturated", "received")
NO_GRU = ["ideal", "hold", "kf", "imm"]


def first_difference(name: str, a: np.ndarray, b: np.ndarray, scale: np.ndarray | None = None,
                     rtol: float = RTOL) -> str | None:
    """None if ``a`` and ``b`` agree within RTOL of the reference ``b``'s scale (or of ``scale``, per last-axis
    component, where given; NaN where both are NaN), else where they first differ: the quantity, then the index in
    row-major order (row, step, ...)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return f"{name}: shapes {a.shape} and {b.shape}"
    if a.dtype == bool or b.dtype == bool:
        bad = a != b
    else:
        both_nan = np.isnan(a) & np.isnan(b)
        finite = np.where(np.isfinite(b), np.abs(b), 0.0)
        own = finite.reshape(-1, b.shape[-1]).max(0) if b.ndim > 1 and b.size else finite.max(initial=0.0)
        scale = own if scale is None else np.maximum(own, scale)
        tol = rtol * np.maximum(scale, FLOOR)  # per last-axis component (scalar for a 1-D array)
        bad = ~both_nan & ~(np.abs(a - b) <= tol) & ~(a == b)  # a == b: equal infinities
        bad |= np.isnan(a) != np.isnan(b)
    if not bad.any():
        return None
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{name} first differs at index {idx} (row, step, ...): numba {a[idx]!r} vs numpy {b[idx]!r}"


def both(cfg, predictor=None):
    runs = {}
    for backend in (SimBackend.numba, SimBackend.numpy):
        c = replace(cfg, sim=replace(cfg.sim, backend=backend))
        runs[backend.value] = evaluate.simulate(c, show_progress=False, predictor=predictor)[0]
    return runs["numba"], runs["numpy"]


def thrust_scale(cfg, ref) -> np.ndarray | None:
    """The scale of M u_lin per DOF (the nominal model's mass matrix, ``plant=hydro``), None under ``plant=fl``."""
    if cfg.plant.kind is not PlantKind.hydro:
        return None
    from uuvgrukf.kernels.hydro import remus100

    M = remus100(munk=cfg.plant.munk).mass  # (5,) diagonal of M_RB + M_A
    return np.abs(ref.u_lin).reshape(-1, 5).max(0) * np.asarray(M).reshape(-1)[-5:]


def assert_equal_runs(cfg, predictor=None, rtol: float = RTOL) -> None:
    fast, ref = both(cfg, predictor)
    assert fast.backend == "numba" and ref.backend == "numpy"
    scales = {"tau": thrust_scale(cfg, ref)}
    problems = [first_difference(n, getattr(fast, n), getattr(ref, n), scales.get(n), rtol) for n in RECORDED]
    problems += [first_difference(f"extras[{n}]", fast.extras[n], ref.extras[n], rtol=rtol) for n in ref.extras]
    assert set(fast.extras) == set(ref.extras)
    problems += [first_difference(f"metrics[{n}]", fast.metrics[n], v, rtol=rtol) for n, v in ref.metrics.items()]
    problems = [p for p in problems if p]
    assert not problems, "\n".join(problems)


def config(duration: float = 40.0, names=NO_GRU, episodes: int = 2, check: bool = True, **groups):
    cfg = short_config(duration, evaluate=replace(EvaluateConfig(), episodes=episodes, estimators=list(names),
                                                  progress=False), **groups)
    if check:
        validate(cfg)
    return cfg


NOISE = [0.5, 0.01, 0.05, 0.005]


@pytest.mark.parametrize("channel", [
    ChannelConfig(loss_rate=0.3),
    ChannelConfig(loss_rate=0.3, noise=NOISE),
    ChannelConfig(kind=ChannelKind.gilbert_elliott, loss_rate=0.5, mean_burst=4.0),
    ChannelConfig(loss_rate=1.0),
], ids=["bernoulli", "noise", "bursts", "total-loss"])
def test_estimators_and_channels(channel):
    assert_equal_runs(config(channel=channel))


@pytest.mark.parametrize("kind", [ScenarioKind.lawnmower, ScenarioKind.waypoints, ScenarioKind.yoyo,
                                  ScenarioKind.random])
def test_scenario_kinds_with_drawn_leaders(kind):
    cfg = config(60.0, channel=ChannelConfig(loss_rate=0.3, noise=NOISE))
    cfg = replace(cfg, scenario=replace(cfg.scenario, kind=kind),
                  evaluate=replace(cfg.evaluate, leader=LeaderMode.drawn))
    validate(cfg)
    assert_equal_runs(cfg)


HYDRO = PlantConfig(kind=PlantKind.hydro, mismatch=0.2, tau_max=[41.0, 10.0, 10.0, 5.0, 2.0], damping=0.0,
                    amplitude=0.0)


# The rate limits bind in about 10 % of the periods; TIGHT saturates nearly every period. Before the plant had
# Fossen's cross-flow and lift damping, TIGHT made the loop chaotic at rounding level (the numpy reference itself,
# started 1e-15 apart, ended 1e-3 m apart after 40 s). With it the loop stays bounded but still amplifies
# rounding about thirtyfold (2.7e-12 m from a 1e-15 relative start: test_tight_limits_amplify_rounding_boundedly),
# so TIGHT is held to 1e-10 of the scale instead of 1e-12 (test_tight_limits).
RATE_LIMITED = replace(HYDRO, tau_rate_max=[100.0, 40.0, 40.0, 10.0, 5.0], substeps=2)
TIGHT = replace(HYDRO, tau_max=[20.0, 5.0, 5.0, 2.0, 0.5], tau_rate_max=[10.0, 5.0, 5.0, 2.0, 1.0], substeps=2)


@pytest.mark.parametrize("plant", [
    HYDRO,
    RATE_LIMITED,
    replace(HYDRO, hold=ThrustHold.u_lin, damping=0.1, amplitude=0.05, munk=True),
    PlantConfig(substeps=3),
], ids=["hydro", "hydro-rate-limited", "hydro-ulin-lumped-munk", "fl-substeps"])
def test_plants(plant):
    cfg = config(40.0, names=["ideal", "kf"], channel=ChannelConfig(loss_rate=0.3))
    assert_equal_runs(replace(cfg, plant=plant))


def test_tight_limits():
    cfg = config(40.0, names=["ideal", "kf"], channel=ChannelConfig(loss_rate=0.3))
    assert_equal_runs(replace(cfg, plant=TIGHT), rtol=1e-10)


@pytest.mark.slow  # why TIGHT gets 1e-10; test_tight_limits keeps the equality fast
def test_tight_limits_amplify_rounding_boundedly():
    """Why TIGHT gets 1e-10: the numpy reference alone, started 1e-15 apart, ends within 1e-10 m (it grew to over
    1e-6 m before the plant's cross-flow and lift damping) with the limits binding in most periods, and within
    1e-13 m with the limits of RATE_LIMITED."""
    from uuvgrukf.sim import params as sim_params

    cfg = config(40.0, names=["ideal"], episodes=1, sim=replace(Config().sim, backend=SimBackend.numpy))
    spread = {}
    original = sim_params.initial_state

    def perturbed(cfg_, p):
        return tuple(x * (1 + 1e-15) for x in original(cfg_, p))

    saturated = {}
    for label, plant in (("tight", TIGHT), ("used", RATE_LIMITED)):
        c = replace(cfg, plant=plant)
        a = evaluate.simulate(c, show_progress=False)[0]
        try:
            evaluate.initial_state = perturbed
            b = evaluate.simulate(c, show_progress=False)[0]
        finally:
            evaluate.initial_state = original
        spread[label] = float(np.abs(a.eta - b.eta).max())
        saturated[label] = float(a.saturated[:, :, 1:].mean())
    assert saturated["tight"] > 0.5, saturated  # the limits bind
    assert spread["tight"] < 1e-10 and spread["used"] < 1e-13, spread


# issue 23: a Gauss-Markov current in every component with a depth profile whose knots the vehicles cross (the
# leader from 10 m down, the followers from 8 m and 12 m), plus the paper's slow sine on the wandering speed
WANDERING = CurrentConfig(speed=GaussMarkovConfig(0.3, 0.02, 0.02, 0.0, 0.6),
                          direction_deg=GaussMarkovConfig(30.0, 3.0, 0.01, -60.0, 120.0),
                          vertical_deg=GaussMarkovConfig(0.0, 0.3, 0.02, -3.0, 3.0), variation=0.1,
                          profile=[[9.0, 1.0], [11.0, 0.4], [13.0, 0.7]])


@pytest.mark.parametrize(("plant", "controller"), [
    (PlantConfig(), {"compensate_current": True}),
    (replace(HYDRO, hold=ThrustHold.u_lin, substeps=2, damping=0.1), {}),
], ids=["fl-compensate", "hydro-ulin"])
def test_gauss_markov_current_with_a_depth_profile(plant, controller):
    cfg = config(30.0, names=["ideal", "kf"], channel=ChannelConfig(loss_rate=0.3), current=WANDERING, plant=plant)
    assert_equal_runs(replace(cfg, controller=replace(cfg.controller, **controller)))


@pytest.mark.parametrize("change", [
    {"switching": Switching.tanh}, {"switching": Switching.sign}, {"rbf": False}, {"compensate_current": True},
    {"sigma": 0.01},
], ids=["tanh", "sign", "no-rbf", "compensate", "sigma"])
def test_controllers(change):
    cfg = config(30.0, names=["ideal", "hold"])
    assert_equal_runs(replace(cfg, controller=replace(cfg.controller, **change)))


def test_five_followers_left_turn_with_imm_modes():
    cfg = config(40.0, channel=ChannelConfig(loss_rate=0.4, noise=NOISE))
    cfg = replace(cfg, formation=replace(cfg.formation, offsets=[[-5, -5, 0], [-5, 5, 0], [-10, 0, 1],
                                                                  [-10, -10, 0], [-10, 10, -1]]),
                  scenario=replace(cfg.scenario, yaw_rate=-abs(cfg.scenario.yaw_rate),
                                   followers_init=[[-6.0, -4.0, 0.0, 0.0, 0.0, 1.0], [-4.0, 6.0, 0.0, 0.0, 0.1, 1.0],
                                                   [-12.0, 1.0, 2.0, 0.0, -0.1, 1.2],
                                                   [-9.0, -12.0, 0.0, 0.0, 0.0, 0.8],
                                                   [-11.0, 9.0, -1.0, 0.0, 0.2, 1.0]]),
                  kalman=replace(cfg.kalman, imm_models=["kinematic", "cv", "kinematic"],
                                 imm_q=[cfg.kalman.q, cfg.kalman.q_cv, [x * 10 for x in cfg.kalman.q]]))
    validate(cfg)
    assert_equal_runs(cfg)


BURSTS = ChannelConfig(kind=ChannelKind.gilbert_elliott, loss_rate=0.5, mean_burst=4.0)


@pytest.mark.parametrize("change", [
    {"max_coast_s": 6.0}, {"transition": Transition.cv}, {"transition": Transition.cv, "max_coast_s": 6.0},
], ids=["coast", "cv", "cv-coast"])
def test_kalman_transitions_and_coasting(change):
    """kf, imm and hold (stopped) through bursts of loss longer than the coast: the coasting branch runs."""
    cfg = config(80.0, names=["hold", "kf", "imm"], channel=BURSTS)
    cfg = replace(cfg, kalman=replace(cfg.kalman, hold=HoldRates.stopped, **change))
    validate(cfg)
    assert_equal_runs(cfg)
    if "max_coast_s" in change:
        ref = evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numpy)),
                                show_progress=False)[0]
        E = cfg.evaluate.episodes
        coasted = (ref.hat[E:, 1:, :, 5:] == 0.0).all(-1)  # kf and imm rows: a stopped leader (rates exactly 0)
        assert coasted.any(), "no estimate coasted"


@pytest.mark.parametrize("channel,compensate", [
    (ChannelConfig(loss_rate=0.3, delay_s=0.55, noise=NOISE), True),
    (replace(BURSTS, delay_s=5.5), True),
    (ChannelConfig(loss_rate=0.3, delay_s=3.2), False),
    (ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.2, source_level_db=95.0), True),
], ids=["delay", "longer-than-a-period", "naive", "acoustic"])
def test_delayed_packets(channel, compensate):
    """Packets that take time (sim.delivery): the fusion at the stamp, its replay when a packet is still in flight
    at the next broadcast, the naive fusion, and the acoustic link's range-dependent delays."""
    cfg = config(60.0, names=["ideal", "hold", "kf", "imm"], channel=channel)
    cfg = replace(cfg, kalman=replace(cfg.kalman, delay_compensation=compensate, max_coast_s=10.0))
    validate(cfg)
    assert_equal_runs(cfg)


def test_any_thread_count_gives_the_same_numbers(monkeypatch):
    """Three loop threads over 6 rows (blocks of unequal work): equal to numpy, and to one thread bit for bit."""
    from uuvgrukf import runtime

    cfg = config(40.0, names=["hold", "kf", "imm"], channel=ChannelConfig(loss_rate=0.3))
    monkeypatch.setattr(runtime, "_threads", 3)  # what apply_threads(3) sets for the loop (runtime.loop_threads)
    assert runtime.loop_threads(6) == 3
    assert_equal_runs(cfg)
    three = evaluate.simulate(cfg, show_progress=False)[0]
    monkeypatch.setattr(runtime, "_threads", 1)
    one = evaluate.simulate(cfg, show_progress=False)[0]
    for n in RECORDED:
        np.testing.assert_array_equal(getattr(three, n), getattr(one, n), err_msg=n)


@pytest.mark.slow  # equality at 600 s; every other case runs 30-80 s (make test-slow)
def test_a_600_s_run():
    cfg = config(600.0, names=["hold", "kf", "imm"], episodes=1,
                 channel=ChannelConfig(kind=ChannelKind.gilbert_elliott, loss_rate=0.3, mean_burst=3.0))
    assert_equal_runs(cfg)


class Extrapolating:
    """A next-state predictor: linear extrapolation of the last two samples; records every call."""

    history_length = 3

    def __init__(self) -> None:
        from uuvgrukf.config import KalmanConfig
        from uuvgrukf.state import expand_groups

        self.r_gru = expand_groups(KalmanConfig().r_gru_floor)
        self.calls: list[np.ndarray] = []

    def predict(self, histories: np.ndarray) -> np.ndarray:
        self.calls.append(histories.copy())
        return 2.0 * histories[:, -1] - histories[:, -2]


class Residual:
    """A residual predictor (uuvgrukf.predictor.residual's interface): residuals growing with the horizon from the
    window's last increment, and a variance head, so that gru, gru_kf and hybrid all correct differently."""

    target = "residual"
    sample_period_s = 4.0
    history_length = 6
    def __init__(self) -> None:
        self.horizons_s = [4.0, 8.0, 12.0, 16.0]
        self.R = np.full((4, 10), 1e-2)
        self.Q = self.R
        self.gains = self.Q / (self.Q + self.R)
        self.calls: list[np.ndarray] = []

    def predict(self, windows, flags):
        self.calls.append(windows.copy())
        inc = windows[:, -1] - windows[:, -2]
        rho = 0.05 * np.arange(1, 5)[None, :, None] * inc[:, None, :] * flags[:, -1, None, None]
        return rho, np.full(rho.shape, 2e-3)


def gru_config(names, channel=None, **predictor):
    channel = ChannelConfig(loss_rate=0.4, noise=NOISE) if channel is None else channel
    cfg = config(60.0, names=names, check=False, channel=channel)
    cfg = replace(cfg, kalman=replace(cfg.kalman, max_coast_s=12.0),
                  predictor=replace(cfg.predictor, **predictor))
    validate(cfg)
    return cfg


@pytest.mark.parametrize("channel", [ChannelConfig(loss_rate=0.4, noise=NOISE),
                                     ChannelConfig(loss_rate=0.4, noise=NOISE, delay_s=5.5),
                                     ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.4, source_level_db=95.0)],
                         ids=["no-delay", "delay", "acoustic"])
def test_next_state_gru_rows_one_predictor_call_per_broadcast(channel):
    """With delays the predictions are made where a lost slot is fused (its arrival), from the history at its
    stamp: the same calls in both backends."""
    cfg = gru_config(["kf", "gru", "gru_kf"], channel=channel)
    fast_p, ref_p = Extrapolating(), Extrapolating()
    fast = evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numba)), show_progress=False,
                             predictor=fast_p)[0]
    ref = evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numpy)), show_progress=False,
                            predictor=ref_p)[0]
    assert len(fast_p.calls) == len(ref_p.calls) > 0  # one call per broadcast that needs the GRU, both backends
    for a, b in zip(fast_p.calls, ref_p.calls, strict=True):
        assert first_difference("histories", a, b) is None
    problems = [first_difference(n, getattr(fast, n), getattr(ref, n)) for n in RECORDED]
    problems += [first_difference(f"metrics[{n}]", fast.metrics[n], v) for n, v in ref.metrics.items()]
    assert not [p for p in problems if p], "\n".join(p for p in problems if p)


@pytest.mark.parametrize("delay_s", [0.0, 0.55], ids=["no-delay", "delay"])
def test_residual_gru_rows(delay_s):
    from uuvgrukf.config import HistoryKind, PredictorTarget

    cfg = gru_config(["kf", "gru", "gru_kf", "hybrid"], ChannelConfig(loss_rate=0.4, noise=NOISE, delay_s=delay_s),
                     target=PredictorTarget.residual,
                     history=HistoryKind.flagged, horizons_s=[4.0, 8.0, 12.0, 16.0], window=5)
    fast_p, ref_p = Residual(), Residual()
    fast = evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numba)), show_progress=False,
                             predictor=fast_p)[0]
    ref = evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=SimBackend.numpy)), show_progress=False,
                            predictor=ref_p)[0]
    assert len(fast_p.calls) == len(ref_p.calls) > 0
    problems = [first_difference(n, getattr(fast, n), getattr(ref, n)) for n in RECORDED]
    problems += [first_difference(f"metrics[{n}]", fast.metrics[n], v) for n, v in ref.metrics.items()]
    assert not [p for p in problems if p], "\n".join(p for p in problems if p)
    # the corrections act: the GRU rows differ from the kf rows
    E = cfg.evaluate.episodes
    assert np.abs(ref.hat[E:2 * E] - ref.hat[:E]).max() > 1e-6


def test_generate_rollout_leader_only():
    from uuvgrukf.estimators.base import Ideal
    from uuvgrukf.sim.params import build_params, initial_state, nominal_episodes
    from uuvgrukf.sim.rollout import RolloutInputs, rollout

    cfg = config(50.0)
    cfg = replace(cfg, scenario=replace(cfg.scenario, kind=ScenarioKind.lawnmower))
    p = build_params(cfg, nominal_episodes(cfg, 3), with_followers=False)
    eta0, eta_dot0 = initial_state(cfg, p)
    inputs = RolloutInputs(broadcast=np.zeros(p.n_steps, bool), received=np.zeros((3, p.n_steps, 0), bool))
    fast, ref = (rollout(p, Ideal(), eta0, eta_dot0, inputs, backend=b) for b in ("numba", "numpy"))
    for n in ("eta", "eta_dot", "u_lin"):
        assert first_difference(n, getattr(fast, n), getattr(ref, n)) is None


def test_chunks_equal_one_batch_and_saved_rows_equal_full_record():
    cfg = config(30.0, episodes=4, channel=ChannelConfig(loss_rate=0.3, noise=NOISE))
    whole = evaluate.simulate(cfg, show_progress=False)[0]
    part = evaluate.simulate(cfg, show_progress=False, episodes=range(1, 3), save_episodes=1)[0]
    E, S = 4, len(NO_GRU)
    rows = np.array([s * E + e for s in range(S) for e in (1, 2)])  # the chunk's rows in the whole batch
    for n, v in part.metrics.items():
        assert first_difference(n, v, whole.metrics[n][rows]) is None
    saved = np.array([s * E + 1 for s in range(S)])  # the chunk saves its first episode of every estimator
    assert part.eta.shape[0] == S
    for n in ("eta", "hat", "tau", "received"):
        assert first_difference(n, getattr(part, n), getattr(whole, n)[saved]) is None


def test_non_finite_state_names_the_row_in_both_backends():
    from uuvgrukf.sim.rollout import NonFiniteStateError

    cfg = config(20.0, names=["ideal", "kf"])
    cfg = replace(cfg, controller=replace(cfg.controller, gamma=1e300))
    messages = []
    for backend in (SimBackend.numba, SimBackend.numpy):
        with pytest.raises(NonFiniteStateError) as info:
            evaluate.simulate(replace(cfg, sim=replace(cfg.sim, backend=backend)), show_progress=False)
        messages.append(str(info.value))
    assert messages[0] == messages[1] and "episode 0 (estimator ideal)" in messages[0]


def test_filterpy_backend_falls_back_to_numpy():
    from uuvgrukf.config import KFBackendKind

    cfg = config(10.0, names=["kf"], episodes=1)
    cfg = replace(cfg, kalman=replace(cfg.kalman, backend=KFBackendKind.filterpy))
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    assert rec.backend == "numpy"


def test_streamed_metrics_equal_the_post_hoc_definitions():
    """The accumulators against the record-based functions of analysis.metrics / analysis.estimate (which sum
    pairwise, so they agree to rounding, not bit for bit)."""
    from uuvgrukf.analysis import estimate
    from uuvgrukf.analysis import metrics as M

    cfg = config(120.0, channel=ChannelConfig(kind=ChannelKind.gilbert_elliott, loss_rate=0.4, mean_burst=3.0))
    cfg = replace(cfg, scenario=replace(cfg.scenario, kind=ScenarioKind.random),
                  evaluate=replace(cfg.evaluate, leader=LeaderMode.drawn))
    validate(cfg)
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    e = np.moveaxis(M.errors(rec.eta, rec.eta_dot, rec.eta_d, rec.eta_dot_d)[:, :, 1:], 1, 2)
    E = cfg.evaluate.episodes
    m = cfg.metrics
    for rows, band in ((slice(0, E), M.bands(m.band_position, m.band_angle, m.band_speed, m.band_rate)),
                       (slice(E, None), M.bands(m.band_position_loss, m.band_angle, m.band_speed, m.band_rate))):
        for name, want in M.follower_metrics(e[rows], rec.t, band, m.t0_s).items():
            np.testing.assert_allclose(rec.metrics[name][rows], want, rtol=1e-11, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(rec.metrics["min_separation_m"], M.min_separation(rec.eta[..., :3]), rtol=1e-12)
    np.testing.assert_array_equal(rec.metrics["min_depth_m"], M.min_depth(rec.eta[..., :3]))
    period = round(cfg.channel.broadcast_period_s / cfg.scenario.dt)
    received = np.moveaxis(rec.received & rec.broadcast[None, :, None].astype(bool), 1, 2)  # (B, F, T)
    phase = estimate.manoeuvring(estimate.changes(rec.yaw_cmd, rec.dive_cmd)[:, None], period, received)
    d = estimate.distance(np.moveaxis(rec.hat[..., :3], 1, 2), np.moveaxis(rec.eta[:, :, :1, :3], 1, 2))
    post = estimate.estimate_metrics(rec.t, m.t0_s, e[..., :3], d, received, phase)
    assert phase.any() and (~phase).any()  # both phases occur
    recent = estimate.manoeuvring(estimate.changes(rec.yaw_cmd, rec.dive_cmd)[:, None], period)
    assert (phase & ~recent).any()  # the loss rule books steps the plan-only rule called steady
    for name, want in post.items():
        np.testing.assert_allclose(rec.metrics[name], want, rtol=1e-11, atol=1e-12, err_msg=name)

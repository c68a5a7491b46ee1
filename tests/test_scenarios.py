"""Leader plans of every scenario kind (issue 10): the paper spiral is MATH S1 exactly, each kind flies as
designed, every plan is twice differentiable within the configured bounds, the followers keep formation in every
kind under ideal communication, and bad scenario input is one error line."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import run_cli

from uuvgrukf.analysis import metrics as M
from uuvgrukf.config import Config, EvaluateConfig, GenerateConfig, LeaderMode, ScenarioKind
from uuvgrukf.kernels.plan import plan_grid
from uuvgrukf.sim.params import build_params, nominal_episodes
from uuvgrukf.sim.scenarios import (
    drawn_plan,
    lawnmower_plan,
    nominal_plan,
    random_plan,
    switch_time,
    waypoints_plan,
    yoyo_min_span,
    yoyo_plan,
)
from uuvgrukf.stages.evaluate import simulate
from uuvgrukf.stages.generate import draw_episodes

KINDS = [k.value for k in ScenarioKind if k is not ScenarioKind.replay]  # replay needs a file: test_replay.py
DT = 0.1
SMOOTHSTEP_DDS = 10.0 / math.sqrt(3.0)  # max |S''| of the quintic smoothstep
SMOOTHSTEP_DDDS = 60.0  # max |S'''|


def kind_config(kind: str, duration_s: float = 1500.0, **scenario) -> Config:
    cfg = Config()
    return replace(cfg, scenario=replace(cfg.scenario, kind=ScenarioKind(kind), duration_s=duration_s, **scenario))


def grid(plans, t0: float = 0.0, t1: float = 1500.0, dt: float = DT):
    t = t0 + np.arange(round((t1 - t0) / dt)) * dt
    return t, plan_grid(plans, t)


# --------------------------------------------------------------------------------------------------------------
# the paper spiral through the plan kernel


def math_s1(t: np.ndarray, R: float, r: float, w: float, z0: float):
    """MATH S1 in closed form (start at the origin heading north): eta, eta_dot, eta_ddot ``(T, 5)``."""
    U, zero = R * r, np.zeros_like(t)
    theta = -math.atan(w / (R * r))
    eta = np.stack([R * np.sin(r * t), R * (1 - np.cos(r * t)), z0 + w * t, zero + theta, r * t], -1)
    eta_dot = np.stack([U * np.cos(r * t), U * np.sin(r * t), zero + w, zero, zero + r], -1)
    eta_ddot = np.stack([-U * r * np.sin(r * t), U * r * np.cos(r * t), zero, zero, zero], -1)
    return eta, eta_dot, eta_ddot


def test_paper_spiral_plan_is_math_s1_to_1e12_over_1500_s():
    cfg = Config()
    s = cfg.scenario
    plan = build_params(cfg, nominal_episodes(cfg), with_followers=False).plan  # the path evaluate takes
    t = np.arange(s.n_steps) * s.dt
    assert t[-1] == pytest.approx(1499.9)
    for got, want in zip((plan.eta[0], plan.eta_dot[0], plan.eta_ddot[0]),
                         math_s1(t, s.radius, s.yaw_rate, s.dive_rate, s.start[2]), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(plan.yaw_cmd == s.yaw_rate) and np.all(plan.dive_cmd == s.dive_rate)


@pytest.mark.parametrize("pitch_on_path", [True, False])
def test_drawn_spirals_are_the_former_reference_kernel(pitch_on_path):
    """The generate spirals (any start pose, both turn directions) against the deleted
    ``kernels/reference.plan_at`` formula: the dataset's leader plans are what they were."""
    cfg = replace(Config(), generate=replace(GenerateConfig(), episodes=8))
    eps = draw_episodes(cfg)
    assert (eps.yaw_rate < 0).any() and (eps.yaw_rate > 0).any()
    t = np.arange(15000) * DT
    g = plan_grid(eps.plan_list(), t, pitch_on_path)
    for e in range(eps.size):
        R, r, w = eps.radius[e], eps.yaw_rate[e], eps.dive_rate[e]
        x0, y0, z0, psi0 = eps.x0[e], eps.y0[e], eps.z0[e], eps.psi0[e]
        U = R * abs(r)
        rho, psi = U / r, psi0 + r * t
        s, c, zero = np.sin(psi), np.cos(psi), np.zeros_like(t)
        theta = -np.arctan(w / U) if pitch_on_path else 0.0
        eta = np.stack([x0 + rho * (s - np.sin(psi0)), y0 - rho * (c - np.cos(psi0)), z0 + w * t, zero + theta,
                        psi], -1)
        eta_dot = np.stack([U * c, U * s, zero + w, zero, zero + r], -1)
        eta_ddot = np.stack([-U * r * s, U * r * c, zero, zero, zero], -1)
        for got, want in ((g.eta[e], eta), (g.eta_dot[e], eta_dot), (g.eta_ddot[e], eta_ddot)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------------------------
# each kind flies as designed


def sharp_turn_shift(U: float, r: float, tau: float) -> float:
    """Sideways shift of a smoothed turn against the sharp one (first order): each switch of the yaw rate by r,
    smoothed over tau, moves the path by U |r| tau^2 int_0^1 (G(x) - (x - 1/2)_+) dx = U |r| tau^2 / 56 towards
    the turn; a turn has two."""
    return 2.0 * U * abs(r) * tau**2 / 56.0


@pytest.mark.parametrize(("leg", "radius", "side", "psi0"), [(200.0, 40.0, 1.0, 0.0), (100.0, 30.0, -1.0, 1.0),
                                                           (300.0, 60.0, 1.0, -2.5)])
@pytest.mark.kernel_free
def test_lawnmower_legs_are_straight_reversed_by_pi_and_of_the_configured_length(leg, radius, side, psi0):
    s = Config().scenario
    U = s.speed
    p = lawnmower_plan(s, (5.0, -3.0, 10.0, psi0), leg, radius, side, 0.0, 1500.0)
    T, r, tau = p.yaw.times, U / radius, switch_time(s, U / radius, s.yaw_accel_max)
    assert np.allclose(p.yaw.values[1::2], side * r * (-1.0) ** np.arange(p.yaw.values[1::2].size))
    np.testing.assert_allclose(np.diff(T)[1::2], math.pi / r, rtol=1e-12)  # 180-degree turns ...
    np.testing.assert_allclose(U * np.diff(T)[0::2], leg, rtol=1e-12)  # ... between legs of `leg` metres
    # straight: commanded r = 0 on the legs, and the smoothed r exactly 0 beyond tau / 2 from any switch
    t, g = grid([p])
    far = np.all(np.abs(t[:, None] - T[None, 1:]) > tau / 2 + 1e-9, axis=1)
    on_leg = g.yaw_cmd[0] == 0
    assert on_leg.any() and (~on_leg).any()
    assert np.abs(g.eta_dot[0, far & on_leg, 4]).max() < 1e-15
    assert np.all(np.abs(g.eta_dot[0, on_leg, 4]) <= r * (1 + 1e-12))
    # heading on consecutive legs (at their middles) differs by +-pi, alternating with the turn direction
    mid_leg = plan_grid([p], (T[0:-1:2] + T[1::2]) / 2)
    dpsi = np.diff(mid_leg.eta[0, :, 4])
    np.testing.assert_allclose(dpsi, side * math.pi * (-1.0) ** np.arange(dpsi.size), atol=1e-9)
    # geometry: the chord between the switches bounding a leg is the leg (the half-ramps at its ends bend it by
    # mm); turn apexes lie leg + 2 R apart along the legs; lanes 2 R apart plus the shift of the smoothed turns
    ends = plan_grid([p], T[1:])
    starts = plan_grid([p], T[:-1])
    chord = np.linalg.norm(ends.eta[0, 0::2, :2] - starts.eta[0, 0::2, :2], axis=1)
    np.testing.assert_allclose(chord, leg, atol=0.01)
    along = np.array([math.cos(psi0), math.sin(psi0)])
    across = np.array([-math.sin(psi0), math.cos(psi0)])
    apex = plan_grid([p], (T[1:-1:2] + T[2::2]) / 2).eta[0, :, :2]
    np.testing.assert_allclose(np.abs(np.diff(apex @ along)), leg + 2 * radius, atol=0.01)
    lanes = mid_leg.eta[0, :, :2] @ across
    shift = sharp_turn_shift(U, r, tau)
    np.testing.assert_allclose(np.diff(lanes), side * (2 * radius + shift) * np.ones(lanes.size - 1),
                               atol=0.05 * shift)


def test_drawn_lawnmowers_stay_in_their_ranges_and_turn_both_ways():
    cfg = kind_config("lawnmower")
    m, U = cfg.scenario.lawnmower, cfg.scenario.speed
    sides = set()
    for seed in range(20):
        p = drawn_plan("lawnmower", cfg, np.random.default_rng(seed))
        leg, r = U * p.yaw.times[1], p.yaw.values[1]
        assert m.leg_length_range[0] <= leg <= m.leg_length_range[1]
        assert m.turn_radius_range[0] <= U / abs(r) <= m.turn_radius_range[1]
        sides.add(np.sign(r))
    assert sides == {-1.0, 1.0}


def test_nominal_waypoints_turn_at_the_configured_radius():
    """The nominal route turns at scenario.waypoints.turn_radius_m (it once drew its radius from
    turn_radius_range and ignored the key)."""
    for radius in (40.0, 55.0):
        cfg = kind_config("waypoints")
        cfg = replace(cfg, scenario=replace(cfg.scenario, waypoints=replace(cfg.scenario.waypoints,
                                                                            turn_radius_m=radius)))
        turns = nominal_plan(cfg).yaw.values[1::2]
        np.testing.assert_allclose(np.abs(turns), cfg.scenario.speed / radius, rtol=1e-12)


@pytest.mark.parametrize("radius", [30.0, 45.0, 60.0])
@pytest.mark.kernel_free
def test_waypoints_are_passed_within_the_shift_of_the_smoothed_turns(radius):
    """Waypoint i (0-based) is passed within (i + 2) sharp_turn_shift: the route is planned as sharp turns and
    legs, and each smoothed turn shifts the path sideways by at most sharp_turn_shift (first order; heading is
    exact after every switch, so the shifts only add up: about 0.1 m per turn at 40 m radius, < 1 m over 1500 s).
    A wrong turn direction or leg would miss by tens of metres."""
    s = Config().scenario
    w, U = s.waypoints, s.speed
    r, tau = U / radius, switch_time(s, U / radius, s.yaw_accel_max)
    shift = sharp_turn_shift(U, r, tau)
    start = np.array([20.0, -10.0])
    for seed in range(6):
        p, points = waypoints_plan(s, (*start, 10.0, 0.7), radius, np.random.default_rng(seed), 1500.0)
        T = p.yaw.times
        assert points.shape[0] >= 3 and np.all(np.abs(points - start) <= w.box_m / 2)
        np.testing.assert_allclose(np.abs(p.yaw.values[1::2]), r, rtol=1e-12)
        legs = U * np.diff(T)[2::2]  # the straight legs after each turn (the last one is open)
        assert np.all((legs >= w.leg_min_m - 1e-9) & (legs <= w.leg_max_m + 1e-9))
        # waypoint i is reached as turn i + 1 starts; the last one somewhere on the last (open) leg
        windows = [(ta - 3 * tau, ta + 3 * tau) for ta in T[3::2]] + [(T[-1], T[-1] + w.leg_max_m / U)]
        assert len(windows) == points.shape[0]
        t = np.arange(0.0, windows[-1][1], 0.1)
        xy = plan_grid([p], t).eta[0, :, :2]
        closest = [np.where((t >= ta) & (t <= tb), np.hypot(*(xy - wp).T), np.inf).argmin()
                   for wp, (ta, tb) in zip(points, windows, strict=True)]
        fine = np.concatenate([np.linspace(t[k] - 0.1, t[k] + 0.1, 201) for k in closest])  # to 1.5 mm
        near = plan_grid([p], fine).eta[0, :, :2].reshape(len(closest), 201, 2)
        miss = np.linalg.norm(near - points[:, None], axis=-1).min(1)
        np.testing.assert_array_less(miss, (np.arange(miss.size) + 2) * shift)
        assert miss.max() < 1.0


@pytest.mark.parametrize(("depth_min", "depth_max", "angle", "legs"),
                         [(10.0, 40.0, 15.0, False), (5.0, 60.0, 8.0, False), (20.0, 50.0, 20.0, True)])
def test_yoyo_spans_the_configured_depths_at_the_dive_angle(depth_min, depth_max, angle, legs):
    cfg = kind_config("yoyo")
    s = replace(cfg.scenario, yoyo=replace(cfg.scenario.yoyo, depth_min_m=depth_min, depth_max_m=depth_max,
                                           dive_angle_deg=angle, legs=legs))
    p = nominal_plan(replace(cfg, scenario=s))
    t, g = grid([p])
    z, theta = g.eta[0, :, 2], g.eta[0, :, 3]
    # on the grid: the depth turns round between samples, at most |w_z_dot| (dt / 2)^2 / 2 <= 4e-5 m short
    sampling = 0.5 * s.pitch_rate_max * s.speed * (DT / 2) ** 2
    assert abs(z.min() - depth_min) <= sampling + 1e-9 and abs(z.max() - depth_max) <= sampling + 1e-9
    # at the turnarounds themselves (the switch centres) the limits exactly, alternating max, min, max, ...
    turns = plan_grid([p], p.dive.times[1:]).eta[0, :, 2]
    limits = np.where(np.arange(turns.size) % 2 == 0, depth_max, depth_min)
    np.testing.assert_allclose(turns, limits, rtol=0, atol=1e-9)
    # the dive angle on the legs, never more
    tau = p.dive.ramps[1]
    steady = np.all(np.abs(t[:, None] - p.dive.times[None, 1:]) > tau / 2 + 1e-9, axis=1)
    np.testing.assert_allclose(np.abs(theta[steady]), math.radians(angle), rtol=0, atol=1e-12)
    assert np.abs(theta).max() <= math.radians(angle) + 1e-12
    np.testing.assert_allclose(np.sign(-theta[steady]), np.sign(g.dive_cmd[0, steady]))
    if legs:  # the heading follows the lawnmower's legs and turns
        want = lawnmower_plan(s, s.start, s.lawnmower.leg_length_m, s.lawnmower.turn_radius_m, 1.0, 0.0, 1500.0)
        np.testing.assert_array_equal(p.yaw.values, want.yaw.values)
        np.testing.assert_array_equal(p.yaw.times, want.yaw.times)
    else:
        assert np.all(g.eta_dot[0, :, 4] == 0) and np.all(g.eta[0, :, 4] == s.start[3])


def test_yoyo_too_shallow_for_its_dive_angle():
    """A span shorter than the smoothed turnarounds need is refused naming the keys, and drawn yo-yos redraw
    such a (span, angle) pair: with spans 20-30 m and angles 15-20 deg about a tenth of the pairs overlap their
    turnarounds, which once failed plan_grid (`switches ... do not overlap`) for ~1.4 % of default draws."""
    cfg = kind_config("yoyo")
    s = cfg.scenario
    assert 20.0 < yoyo_min_span(s, 20.0) < 30.0 < yoyo_min_span(s, 25.0)
    with pytest.raises(ValueError, match=r"scenario\.yoyo\.depth_min_m.*scenario\.yoyo\.dive_angle_deg"):
        yoyo_plan(s, s.start, 10.0, 30.0, 20.0, 1500.0)
    s = replace(s, yoyo=replace(s.yoyo, depth_span_range=[20.0, 30.0], dive_angle_range=[15.0, 20.0]))
    cfg = replace(cfg, scenario=s)
    plans = [drawn_plan("yoyo", cfg, np.random.default_rng(seed)) for seed in range(40)]
    g = plan_grid(plans, np.arange(0.0, 1500.0, 1.0))  # checks every schedule
    span = g.eta[:, :, 2].max(1) - g.eta[:, :, 2].min(1)
    assert np.all((span > 20.0 - 0.01) & (span < 30.0 + 0.01))  # a 1-s grid misses the turnarounds by <= 4 mm
    assert np.degrees(np.abs(g.eta[:, :, 3]).max()) > 18.0  # steep angles are still drawn


def test_yoyo_turns_round_at_the_limits_up_to_the_end_of_the_horizon():
    """Whatever the duration, the last turnaround is in the plan: it once stopped at the last switch before the
    horizon, so a run ending within a smoothing of the next turnaround dived up to 0.15625 w_z tau (2.6 m here)
    past the limit (durations 1070 s and 1075 s)."""
    for duration in np.arange(1000.0, 1100.0, 5.0):
        cfg = kind_config("yoyo", duration_s=float(duration))
        z = plan_grid([nominal_plan(cfg)], np.arange(cfg.scenario.n_steps) * DT).eta[0, :, 2]
        y = cfg.scenario.yoyo
        assert y.depth_min_m - 1e-4 <= z.min() and z.max() <= y.depth_max_m + 1e-4, (duration, z.min(), z.max())


@pytest.mark.parametrize("switch_mean_s", [60.0, 120.0])
def test_random_switches_with_the_configured_mean_interval(switch_mean_s):
    """Intervals are d_min + Exp(switch_mean_s - d_min): over ~2000-3000 intervals the sample mean lies within
    4 standard errors ((switch_mean_s - d_min) / sqrt(n), < 3 s) of switch_mean_s, none is shorter than d_min,
    and their spread is the exponential's (std = switch_mean_s - d_min, within 10 %); values are uniform within
    the maxima."""
    cfg = kind_config("random")
    s = replace(cfg.scenario, random=replace(cfg.scenario.random, switch_mean_s=switch_mean_s))
    rd = s.random
    d_min = max(switch_time(s, 2 * rd.yaw_rate_max, s.yaw_accel_max),
                switch_time(s, 2 * rd.dive_rate_max, s.pitch_rate_max * s.speed))
    intervals, yaw, dive = [], [], []
    for seed in range(3):
        p = random_plan(s, s.start, np.random.default_rng(seed), horizon=switch_mean_s * 1000)
        np.testing.assert_array_equal(p.yaw.times, p.dive.times)  # yaw and dive rate switch together
        intervals.append(np.diff(p.yaw.times))
        yaw.append(p.yaw.values)
        dive.append(p.dive.values)
    d, yaw, dive = np.concatenate(intervals), np.concatenate(yaw), np.concatenate(dive)
    se = (switch_mean_s - d_min) / math.sqrt(d.size)
    assert d.size > 2000
    assert abs(d.mean() - switch_mean_s) < 4 * se, (d.mean(), se)
    assert d.min() >= d_min - 1e-9
    assert abs(d.std() / (switch_mean_s - d_min) - 1) < 0.1
    for values, vmax in ((yaw, rd.yaw_rate_max), (dive, rd.dive_rate_max)):
        assert np.abs(values).max() <= vmax and np.abs(values).max() > 0.99 * vmax
        assert abs(values.mean()) < 4 * vmax / math.sqrt(3 * values.size)  # uniform on [-max, max]
        assert abs(np.abs(values).mean() / vmax - 0.5) < 0.05


@pytest.mark.kernel_free
def test_random_depth_stays_in_its_band():
    """A dive turns back before leaving depth_range; the smoothing can carry the depth past the sharp command by
    at most |jump| tau G(1/2) <= 2 dive_rate_max tau / 12.8 (0.2 m here). A 15-m band, so that both ends are
    reached within 2000 s."""
    cfg = kind_config("random")
    s = replace(cfg.scenario, random=replace(cfg.scenario.random, depth_range=[5.0, 20.0]))
    rd = s.random
    tau = switch_time(s, 2 * rd.dive_rate_max, s.pitch_rate_max * s.speed)
    slack = 2 * rd.dive_rate_max * tau * 0.078125
    plans = [random_plan(s, s.start, np.random.default_rng(seed), horizon=2000.0) for seed in range(2)]
    z = plan_grid(plans, np.arange(0.0, 2000.0, 0.5)).eta[..., 2]
    assert z.min() >= rd.depth_range[0] - slack and z.max() <= rd.depth_range[1] + slack
    assert np.all(z.min(1) < rd.depth_range[0] + 2.0) and np.all(z.max(1) > rd.depth_range[1] - 2.0)


# --------------------------------------------------------------------------------------------------------------
# every plan: twice differentiable, bounded yaw acceleration and pitch rate


def jerk_bounds(s, speed: float, yaw_rate_max: float) -> np.ndarray:
    """Bounds on |d eta_ddot / dt| of a plan, per component, from the smoothing rules (S = quintic smoothstep,
    tau >= 15/8 |jump| / bound and tau >= min_switch_s, so |jump| / tau^k <= (8/15) bound / min_switch_s^(k-1)):
    x, y: U (|r_dot| + r^2); z: |w_z''| <= max|S''| (8/15) pitch_rate_max U / min_switch_s; psi: the same with
    yaw_accel_max; theta = -atan(w_z / U): |theta'''| <= 2 |w'|^3 / U^3 + 3 (0.65 / U^2) |w'| |w''| + |w'''| / U."""
    a, ms = s.yaw_accel_max, s.min_switch_s
    wd = s.pitch_rate_max * speed  # |w_z'|
    wdd = SMOOTHSTEP_DDS * (8 / 15) * wd / ms
    wddd = SMOOTHSTEP_DDDS * (8 / 15) * wd / ms**2
    theta = 2 * wd**3 / speed**3 + 3 * 0.65 * wd * wdd / speed**2 + wddd / speed
    xy = speed * (a + yaw_rate_max**2)
    return np.array([xy, xy, wdd, theta, SMOOTHSTEP_DDS * (8 / 15) * a / ms])


def plans_of_kind(kind: str, seeds=range(4)):
    """The kind's nominal plan and drawn plans of a few seeds (with the yo-yo on lawnmower legs too)."""
    cfg = kind_config(kind)
    plans = [nominal_plan(cfg)] + [drawn_plan(kind, cfg, np.random.default_rng(seed)) for seed in seeds]
    if kind == "yoyo":
        legs = replace(cfg, scenario=replace(cfg.scenario, yoyo=replace(cfg.scenario.yoyo, legs=True)))
        plans.append(nominal_plan(legs))
    return cfg, plans


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.kernel_free
def test_every_plan_is_twice_differentiable_without_jumps(kind):
    """Central differences of eta match eta_dot within h^2 / 6 max|eta'''| (so O(h^2), at h = 0.1 and 0.05 s);
    of eta_dot they match eta_ddot at O(h^2) (halving h divides the error by >= 3), except theta, whose third
    derivative jumps where a dive-rate smoothing starts or ends (the smoothstep is C^2, so theta_ddot is
    continuous but theta''' is not): there the error is O(h), within h max|theta'''| / 2. No jumps: eta_ddot
    changes per step by at most dt max|eta'''|, and halving dt halves that change (a jump would not)."""
    cfg, plans = plans_of_kind(kind, seeds=range(2))
    s = cfg.scenario
    t = 0.5 + np.arange(7495) * 2 * DT
    g0 = plan_grid(plans, t)
    speed = np.array([p.speed for p in plans])
    J = np.stack([jerk_bounds(s, U, max(s.yaw_rate_max, np.abs(g0.eta_dot[e, :, 4]).max()))
                  for e, U in enumerate(speed)])[:, None, :]  # (E, 1, 5)
    second = {}
    for h in (0.1, 0.05):
        gp, gm = plan_grid(plans, t + h), plan_grid(plans, t - h)
        err1 = np.abs((gp.eta - gm.eta) / (2 * h) - g0.eta_dot)
        assert np.all(err1 <= h**2 / 6 * J + 1e-10), (h, err1.max((0, 1)))
        second[h] = np.abs((gp.eta_dot - gm.eta_dot) / (2 * h) - g0.eta_ddot).max((0, 1))
    for j in (0, 1, 2, 4):
        if second[0.1][j] > 1e-9:
            assert second[0.1][j] / second[0.05][j] >= 3.0, (j, second)
    assert second[0.1][3] <= 0.1 * J[..., 3].max() / 2
    assert not jumps(plans, J)


def jumps(plans, J: np.ndarray) -> list[str]:
    """Where eta_ddot jumps: a change per step above dt J ``(E, 1, 5)``, or one that does not halve with dt."""
    found, step = [], {}
    for dt in (DT, DT / 2):
        g = plan_grid(plans, np.arange(round(1500 / dt)) * dt)
        change = np.abs(np.diff(g.eta_ddot, axis=1))
        found += [f"dt {dt}: component {j} changes by {change[..., j].max():.3g} per step"
                  for j in range(5) if np.any(change[..., j] > dt * J[..., j] + 1e-12)]
        step[dt] = change.max((0, 1))
    assert (step[DT] > 1e-12).any()
    found += [f"component {j} does not halve with dt" for j in range(5)
              if step[DT][j] > 1e-12 and step[DT][j] / step[DT / 2][j] < 1.8]
    return found


def test_the_jump_check_finds_an_unsmoothed_switch():
    """The check above on a lawnmower whose switches are (almost) not smoothed (0.01-s ramps): r changes by
    U / R within one step, so eta_ddot[psi] changes by far more than dt max|r''| between samples."""
    s = Config().scenario
    p = lawnmower_plan(s, s.start, 200.0, 40.0, 1.0, 0.0, 1500.0)
    sharp = replace(p, yaw=replace(p.yaw, ramps=np.where(p.yaw.ramps > 0, 0.01, 0.0)))
    J = jerk_bounds(s, s.speed, s.yaw_rate_max)[None, None, :]
    assert not jumps([p], J)
    assert any("component 4 changes" in f for f in jumps([sharp], J))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.kernel_free
def test_yaw_acceleration_pitch_rate_and_turn_rate_stay_within_the_configured_bounds(kind):
    cfg, plans = plans_of_kind(kind, seeds=range(5))
    s = cfg.scenario
    _, g = grid(plans)
    assert np.abs(g.eta_ddot[..., 4]).max() <= s.yaw_accel_max * (1 + 1e-9)
    assert np.abs(g.eta_dot[..., 3]).max() <= s.pitch_rate_max * (1 + 1e-9)
    if kind != "spiral":  # the spirals come from generate's ranges (|r| <= 0.04), the others at speed U
        assert np.abs(g.eta_dot[..., 4]).max() <= s.yaw_rate_max * (1 + 1e-9)
        np.testing.assert_allclose(np.hypot(g.eta_dot[..., 0], g.eta_dot[..., 1]), s.speed, rtol=1e-12)
    if kind in ("lawnmower", "waypoints", "random"):  # the bound is reached, so it is the one that acts
        assert np.abs(g.eta_ddot[..., 4]).max() > 0.99 * s.yaw_accel_max
    if kind in ("yoyo", "random"):
        assert np.abs(g.eta_dot[..., 3]).max() > 0.99 * s.pitch_rate_max


# --------------------------------------------------------------------------------------------------------------
# the formation under ideal communication, every kind

POSITION_BOUND_M = 0.05  # measured <= 0.016 m in every kind (nominal and drawn); the paper's §5.1 claim is < 0.1 m
HEADING_STEADY_RAD = 0.03  # the paper's §5.1 row 4 bound, away from yaw-rate switches
HEADING_SWITCH_RAD = 0.35  # measured <= 0.31 rad right after a switch (see below)


@pytest.mark.parametrize("leader", ["nominal", "drawn"])
@pytest.mark.parametrize("kind", KINDS)
def test_followers_keep_formation_in_every_kind(kind, leader):
    """300 s with the paper's gains, current and uncertainty: after t0 = 100 s every follower's position error
    stays below 5 cm and theta below 1e-3 rad. The heading error does not follow the paper's bound through a
    yaw-rate switch: formation.follower_desired takes r constant (MATH Eq. 31), so the followers' desired yaw
    offset atan2(r rho_x, U - r rho_y) steps by ~0.2 rad over the few-second smoothing with no eta_dot_d to
    match, and the heading converges back with a ~12 s time constant: below 0.03 rad 45 s after a switch, below
    0.35 rad throughout. The position error, which the formation is about, stays at centimetres."""
    cfg = kind_config(kind, duration_s=300.0)
    cfg = replace(cfg, evaluate=replace(EvaluateConfig(), estimators=["ideal"], episodes=1,
                                        leader=LeaderMode(leader), progress=False))
    rec, _, _ = simulate(cfg, show_progress=False)
    e = M.errors(rec.eta, rec.eta_dot, rec.eta_d, rec.eta_dot_d)[0]  # (T, N, 10)
    after = rec.t >= cfg.metrics.t0_s
    position = np.linalg.norm(e[after][:, :, :3], axis=-1)  # (T', N)
    assert position[:, 1:].max() < POSITION_BOUND_M, position.max(0)
    assert position[:, 0].max() < POSITION_BOUND_M  # the leader on its plan
    assert np.abs(e[after][:, 1:, 3]).max() < 1e-3
    heading = np.abs(e[after][:, 1:, 4]).max(-1)
    switches = rec.t[1:][np.diff(rec.yaw_cmd[0]) != 0]
    since = rec.t[after][:, None] - switches[None, :]
    steady = np.all((since > 45.0) | (since < -10.0), axis=1)  # a smoothing starts <= 9.4 s before its switch
    assert steady.sum() > 100
    assert heading[steady].max() < HEADING_STEADY_RAD
    assert heading.max() < HEADING_SWITCH_RAD
    if kind in ("spiral", "yoyo"):  # no yaw-rate switch: the paper's bound throughout
        assert switches.size == 0 and heading.max() < HEADING_STEADY_RAD


# --------------------------------------------------------------------------------------------------------------
# bad input through the command line


@pytest.mark.parametrize(("overrides", "key"), [
    (["scenario.kind=zigzag"], "scenario.kind"),
    (["scenario.lawnmower.turn_radius_m=10"], "scenario.lawnmower.turn_radius_m"),
    (["scenario.yoyo.depth_min_m=50"], "scenario.yoyo.depth_min_m"),
    (["scenario=yoyo", "scenario.yoyo.depth_max_m=15"], "scenario.yoyo.dive_angle_deg"),
])
@pytest.mark.kernel_free
def test_bad_scenario_is_one_error_line_naming_the_key(tmp_path, overrides, key):
    run = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", f"hydra.run.dir={run}", "evaluate.estimators=[ideal]", *overrides,
                   cwd=tmp_path)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and key in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not run.exists()

"""Leader plans of every scenario kind (issue: manoeuvre families), as :class:`EpisodePlan` schedules.

- ``spiral``: the paper's spiral dive, one segment (MATH S1): U = R_t |r|.
- ``lawnmower``: straight legs of ``leg_length_m`` joined by 180-degree turns of ``turn_radius_m``, alternating
  direction (the first turn's side is a parameter); optional constant dive.
- ``waypoints``: at each waypoint turn (radius ``turn_radius_m``) until the next waypoint is dead ahead, then
  fly a straight leg to it; waypoints drawn in a box centred on the start, legs of ``leg_min_m``-``leg_max_m``.
- ``yoyo``: constant heading (or the lawnmower's legs) with the depth cycling between ``depth_min_m`` and
  ``depth_max_m`` at ``dive_angle_deg``; each leg is commanded a little past the limits so that the smoothed
  plan turns round exactly at them.
- ``random``: yaw and dive rate piecewise constant, values uniform within the maxima, switching after
  ``d_min + Exp(switch_mean_s - d_min)`` s (mean exactly ``switch_mean_s``; d_min is the longest smoothing, so
  switches never overlap); a dive turns back at the ends of ``depth_range``.
- ``replay``: a recorded vehicle's track (:mod:`uuvgrukf.sim.replay`), from ``scenario.replay.start_s``; drawn
  (``evaluate.leader=drawn``, the ``replay`` family of ``generate.tracks``): a window of ``scenario.duration_s`` at
  a random start.

Every switch is smoothed (:mod:`uuvgrukf.kernels.plan`) over tau = max(min_switch_s, 15/8 |jump| / bound) with
the bound ``yaw_accel_max`` for the yaw rate and ``pitch_rate_max * U`` for the dive rate (|theta_dot| <=
|w_z_dot| / U), which keeps |r_dot| and |theta_dot| within those bounds.
"""

from __future__ import annotations

import math

import numpy as np

from uuvgrukf.config import Config, ScenarioConfig, ScenarioKind
from uuvgrukf.config.scenario import YOYO_OVERSHOOT
from uuvgrukf.kernels.plan import EpisodePlan, Schedule


def switch_time(s: ScenarioConfig, jump: float, bound: float) -> float:
    """The smoothing duration of a switch by ``jump`` whose derivative must stay within ``bound`` (the config
    owns the rule, so that it can refuse plans whose switches cannot fit: ``ScenarioConfig.check_plans``)."""
    return s.switch_time(jump, bound)


def _schedule(segments: list[tuple[float, float]], ramp) -> Schedule:
    """(duration, value) segments -> a schedule whose switches are smoothed over ``ramp(jump)``."""
    times, values, ramps = [0.0], [segments[0][1]], [0.0]
    t = segments[0][0]
    for duration, value in segments[1:]:
        if value != values[-1]:
            times.append(t)
            values.append(value)
            ramps.append(ramp(value - values[-2]))
        t += duration
    return Schedule(np.array(times), np.array(values), np.array(ramps))


def _yaw(s: ScenarioConfig, segments: list[tuple[float, float]]) -> Schedule:
    return _schedule(segments, lambda jump: switch_time(s, jump, s.yaw_accel_max))


def _dive(s: ScenarioConfig, segments: list[tuple[float, float]]) -> Schedule:
    return _schedule(segments, lambda jump: switch_time(s, jump, s.pitch_rate_max * s.speed))


def spiral_plan(radius: float, yaw_rate: float, dive_rate: float, start) -> EpisodePlan:
    """The paper's spiral (MATH S1) from ``start`` = (x0, y0, z0, psi0)."""
    x0, y0, z0, psi0 = (float(v) for v in start)
    return EpisodePlan(radius * abs(yaw_rate), x0, y0, z0, psi0, Schedule.constant(yaw_rate),
                       Schedule.constant(dive_rate))


def _lawnmower_yaw(s: ScenarioConfig, leg: float, radius: float, side: float, horizon: float):
    U = s.speed
    r = side * U / radius
    segments, t, sign = [], 0.0, 1.0
    while t <= horizon:
        segments += [(leg / U, 0.0), (math.pi / abs(r), sign * r)]
        t += leg / U + math.pi / abs(r)
        sign = -sign
    return segments


def lawnmower_plan(s: ScenarioConfig, start, leg: float, radius: float, side: float, dive_rate: float,
                   horizon: float) -> EpisodePlan:
    x0, y0, z0, psi0 = (float(v) for v in start)
    yaw = _yaw(s, _lawnmower_yaw(s, leg, radius, side, horizon))
    return EpisodePlan(s.speed, x0, y0, z0, psi0, yaw, Schedule.constant(dive_rate))


def _turn_to(p: np.ndarray, psi: float, target: np.ndarray, radius: float) -> tuple[float, float, float] | None:
    """Turn on a circle of ``radius`` towards ``target``, then go straight: (signed turn angle, leg, heading)."""
    bearing = math.atan2(target[1] - p[1], target[0] - p[0])
    side = 1.0 if math.remainder(bearing - psi, 2 * math.pi) >= 0 else -1.0  # r > 0 turns psi up
    centre = p + side * radius * np.array([-math.sin(psi), math.cos(psi)])
    v = target - centre
    D = math.hypot(v[0], v[1])
    if radius * 1.001 >= D:
        return None
    leg = math.sqrt(D * D - radius * radius)
    heading = math.atan2(v[1], v[0]) + side * math.atan2(radius, leg)
    turn = side * ((side * (heading - psi)) % (2 * math.pi))
    return turn, leg, heading


def waypoints_plan(s: ScenarioConfig, start, radius: float, rng: np.random.Generator,
                   horizon: float) -> tuple[EpisodePlan, np.ndarray]:
    """A route and its waypoints ``(n, 2)``: from each pose, draw the next waypoint (in the box, a straight leg
    of leg_min..leg_max after the turn, a turn that the smoothing can fly), turn to it and fly to it."""
    w = s.waypoints
    U = s.speed
    x0, y0, z0, psi0 = (float(v) for v in start)
    centre = np.array([x0, y0])
    tau = switch_time(s, U / radius, s.yaw_accel_max)
    # a short straight start, so that the first turn is smoothed like every other switch
    p, psi, t = centre + U * tau * np.array([math.cos(psi0), math.sin(psi0)]), psi0, tau
    segments: list[tuple[float, float]] = [(tau, 0.0)]
    points = []
    while t <= horizon:
        for _ in range(1000):
            target = centre + rng.uniform(-w.box_m / 2, w.box_m / 2, size=2)
            route = _turn_to(p, psi, target, radius)
            if route is None:
                continue
            turn, leg, heading = route
            if w.leg_min_m <= leg <= w.leg_max_m and abs(turn) * radius / U >= tau and leg / U >= tau:
                break
        else:
            raise ValueError("waypoints: no reachable waypoint found; enlarge scenario.waypoints.box_m")
        segments += [(abs(turn) * radius / U, math.copysign(U / radius, turn)), (leg / U, 0.0)]
        p, psi, t = target, heading, t + abs(turn) * radius / U + leg / U
        points.append(target)
    yaw = _yaw(s, segments)
    return EpisodePlan(U, x0, y0, z0, psi0, yaw, Schedule.constant(0.0)), np.array(points)


def yoyo_min_span(s: ScenarioConfig, angle_deg: float) -> float:
    """The shortest depth span a yo-yo at ``angle_deg`` can fly (``ScenarioConfig.yoyo_min_span``)."""
    return s.yoyo_min_span(angle_deg)


def yoyo_plan(s: ScenarioConfig, start, depth_min: float, depth_max: float, angle_deg: float,
              horizon: float) -> EpisodePlan:
    """Depth cycles between the limits; the start depth is ``depth_min`` (the start's own depth is ignored)."""
    x0, y0, _, psi0 = (float(v) for v in start)
    U = s.speed
    w = U * math.tan(math.radians(angle_deg))
    tau = switch_time(s, 2 * w, s.pitch_rate_max * U)
    extra = YOYO_OVERSHOOT * w * tau  # command past each limit so that the smoothed depth turns at it
    span = depth_max - depth_min
    if span < yoyo_min_span(s, angle_deg):
        raise ValueError(
            f"yoyo: a depth span of {span:.4g} m at {angle_deg:.4g} deg is too short for its smoothed turnarounds "
            f"(at least {yoyo_min_span(s, angle_deg):.4g} m): widen scenario.yoyo.depth_min_m..depth_max_m (or "
            f"depth_span_range) or lower scenario.yoyo.dive_angle_deg (or dive_angle_range)")
    segments, t, sign = [((span + extra) / w, w)], (span + extra) / w, -1.0
    while t - tau / 2 <= horizon:  # every turnaround whose smoothing starts within the horizon (else it overshoots)
        segments.append(((span + 2 * extra) / w, sign * w))
        t += (span + 2 * extra) / w
        sign = -sign
    dive = _dive(s, segments)
    if s.yoyo.legs:
        yaw = _yaw(s, _lawnmower_yaw(s, s.lawnmower.leg_length_m, s.lawnmower.turn_radius_m, 1.0, horizon))
    else:
        yaw = Schedule.constant(0.0)
    return EpisodePlan(U, x0, y0, depth_min, psi0, yaw, dive)


def random_plan(s: ScenarioConfig, start, rng: np.random.Generator, horizon: float) -> EpisodePlan:
    rd, U = s.random, s.speed
    x0, y0, z0, psi0 = (float(v) for v in start)
    d_min = s.random_min_segment()
    if rd.switch_mean_s <= d_min:
        raise ValueError(f"scenario.random.switch_mean_s must exceed the longest switch ({d_min:.3g} s)")
    (lo, hi), yaw, dive, t, z = rd.depth_range, [], [], 0.0, z0
    while t <= horizon:
        duration = d_min + rng.exponential(rd.switch_mean_s - d_min)
        r = rng.uniform(-rd.yaw_rate_max, rd.yaw_rate_max)
        wz = rng.uniform(-rd.dive_rate_max, rd.dive_rate_max)
        if not lo <= z + wz * duration <= hi:
            wz = -wz  # turn back before leaving the depth band
        if not lo <= z + wz * duration <= hi:  # out either way (a long segment, a narrow band): as far as it allows
            wz = float(np.clip(np.clip(wz, (lo - z) / duration, (hi - z) / duration), -rd.dive_rate_max,
                               rd.dive_rate_max))
        yaw.append((duration, r))
        dive.append((duration, wz))
        t, z = t + duration, z + wz * duration
    return EpisodePlan(U, x0, y0, z0, psi0, _yaw(s, yaw), _dive(s, dive))


def nominal_plan(cfg: Config) -> EpisodePlan:
    """The scenario's own plan from ``scenario.start`` with its nominal values."""
    s = cfg.scenario
    horizon = s.duration_s
    if s.kind is ScenarioKind.spiral:
        return spiral_plan(s.radius, s.yaw_rate, s.dive_rate, s.start)
    if s.kind is ScenarioKind.lawnmower:
        m = s.lawnmower
        return lawnmower_plan(s, s.start, m.leg_length_m, m.turn_radius_m, 1.0, m.dive_rate, horizon)
    if s.kind is ScenarioKind.yoyo:
        y = s.yoyo
        return yoyo_plan(s, s.start, y.depth_min_m, y.depth_max_m, y.dive_angle_deg, horizon)
    if s.kind is ScenarioKind.replay:  # the recorded track from scenario.replay.start_s (uuvgrukf.sim.replay)
        from uuvgrukf.sim.replay import scenario_plan

        return scenario_plan(s)
    # waypoints and random are random by nature: the nominal plan is the one of the scenario's own stream
    # (waypoints turn at the nominal scenario.waypoints.turn_radius_m)
    rng = np.random.default_rng(cfg.seed)
    if s.kind is ScenarioKind.waypoints:
        return waypoints_plan(s, s.start, s.waypoints.turn_radius_m, rng, horizon)[0]
    return drawn_plan(s.kind.value, cfg, rng, start=s.start)


def drawn_plan(family: str, cfg: Config, rng: np.random.Generator, start=None) -> EpisodePlan:
    """A plan of ``family`` (a scenario kind, or ``paper`` = spiral) with its parameters drawn from the ranges;
    the start pose too unless given (x, y from generate.start_xy, depth from generate.start_depth, any psi)."""
    s, g = cfg.scenario, cfg.generate
    horizon = s.duration_s
    if family == "replay":  # a window of scenario.duration_s of a recorded track (uuvgrukf.sim.replay)
        from uuvgrukf.sim.replay import drawn_window, track_files

        return drawn_window(s, rng, track_files(g.tracks) if g.tracks else None)
    if start is None:
        start = (rng.uniform(*g.start_xy), rng.uniform(*g.start_xy), rng.uniform(*g.start_depth),
                 rng.uniform(-math.pi, math.pi))
    side = 1.0 if rng.random() < 0.5 else -1.0  # turn direction where a kind has one
    if family in ("paper", "spiral"):
        yaw = rng.uniform(*g.yaw_rate) * (side if g.both_directions else 1.0)
        return spiral_plan(rng.uniform(*g.radius), yaw, rng.uniform(*g.dive_rate), start)
    if family == "lawnmower":
        m = s.lawnmower
        return lawnmower_plan(s, start, rng.uniform(*m.leg_length_range), rng.uniform(*m.turn_radius_range), side,
                              m.dive_rate, horizon)
    if family == "waypoints":
        return waypoints_plan(s, start, rng.uniform(*s.waypoints.turn_radius_range), rng, horizon)[0]
    if family == "yoyo":  # (span, angle) redrawn where the span is too short for the angle's turnarounds
        y = s.yoyo
        depth_min = float(start[2])
        for _ in range(1000):
            span, angle = rng.uniform(*y.depth_span_range), rng.uniform(*y.dive_angle_range)
            if span >= yoyo_min_span(s, angle):
                return yoyo_plan(s, start, depth_min, depth_min + span, angle, horizon)
        raise ValueError("yoyo: no drawn depth span fits its dive angle's turnarounds; widen "
                         "scenario.yoyo.depth_span_range or lower scenario.yoyo.dive_angle_range")
    if family == "random":
        return random_plan(s, start, rng, horizon)
    raise ValueError(f"unknown leader family {family!r}")

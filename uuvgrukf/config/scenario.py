"""The ``scenario`` group: the leader's plan (its kind and the nominal values and ranges of every kind), the
simulated time and the followers' start. Units and symbols in the field comments (MATH S1, §7)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from uuvgrukf.config.rules import require, require_positive, require_range
from uuvgrukf.errors import UserError

SMOOTHSTEP_PEAK = 15.0 / 8.0  # max of S' for the quintic smoothstep of a plan switch (uuvgrukf.kernels.plan)
YOYO_OVERSHOOT = 0.15625  # the smoothed depth turns round w tau * this short of the command (2 G(1/2))


class ScenarioKind(enum.Enum):
    """The leader's plan (issue: manoeuvre families): the paper's spiral or a survey manoeuvre."""

    spiral = "spiral"
    lawnmower = "lawnmower"
    waypoints = "waypoints"
    yoyo = "yoyo"
    random = "random"
    replay = "replay"  # a recorded vehicle's track (scenario.replay, uuvgrukf.sim.replay)


class ReplayMode(enum.Enum):
    """How the leader follows a recorded track."""

    track = "track"  # it flies the resampled track as its plan, with its own controller and plant
    kinematic = "kinematic"  # it is the resampled track: its state is the recorded motion at every step


class ReplayAttitude(enum.Enum):
    """Where a replayed leader's heading and pitch come from."""

    path = "path"  # psi = the course of the smoothed path, theta = -atan(z_dot / U) (or 0: pitch_on_path=false)
    recorded = "recorded"  # the log's psi (unwrapped, smoothed) and theta where given


class AngleUnit(enum.Enum):
    rad = "rad"
    deg = "deg"


class JumpPolicy(enum.Enum):
    """What a replay does with a position jump faster than scenario.replay.max_speed_mps."""

    smooth = "smooth"  # spread it over the scenario.replay.jump_window_s before it (a dead-reckoning fix)
    refuse = "refuse"  # an error naming the row


@dataclass(frozen=True)
class LawnmowerConfig:
    """Straight legs joined by 180-degree turns of alternating direction; optional constant dive."""

    leg_length_m: float = 200.0
    turn_radius_m: float = 40.0
    dive_rate: float = 0.0  # [m/s]
    leg_length_range: list[float] = field(default_factory=lambda: [100.0, 300.0])  # drawn plans
    turn_radius_range: list[float] = field(default_factory=lambda: [30.0, 60.0])

    def check(self) -> None:
        require_positive(self, "scenario.lawnmower", ("leg_length_m", "turn_radius_m"))
        require_range("scenario.lawnmower.leg_length_range", self.leg_length_range, lo=1e-9)
        require_range("scenario.lawnmower.turn_radius_range", self.turn_radius_range, lo=1e-9)


@dataclass(frozen=True)
class WaypointsConfig:
    """A route through random waypoints in a square box centred on the start: turn, then a straight leg."""

    box_m: float = 600.0  # side of the box [m]
    leg_min_m: float = 50.0  # straight-leg length range [m]
    leg_max_m: float = 300.0
    turn_radius_m: float = 40.0
    turn_radius_range: list[float] = field(default_factory=lambda: [30.0, 60.0])  # drawn plans

    def check(self) -> None:
        require_positive(self, "scenario.waypoints", ("box_m", "leg_min_m", "turn_radius_m"))
        require(self.leg_min_m < self.leg_max_m,
                f"scenario.waypoints.leg_min_m ({self.leg_min_m}) must be < scenario.waypoints.leg_max_m "
                f"({self.leg_max_m})")
        require(self.leg_max_m <= self.box_m,
                f"scenario.waypoints.leg_max_m ({self.leg_max_m}) must not exceed scenario.waypoints.box_m "
                f"({self.box_m})")
        require_range("scenario.waypoints.turn_radius_range", self.turn_radius_range, lo=1e-9)


@dataclass(frozen=True)
class YoyoConfig:
    """Depth cycling between depth_min_m and depth_max_m at a bounded dive angle; constant heading or legs."""

    depth_min_m: float = 10.0
    depth_max_m: float = 40.0
    dive_angle_deg: float = 15.0  # |theta| on the dive and climb legs
    legs: bool = False  # true: the heading follows scenario.lawnmower's legs and turns
    depth_span_range: list[float] = field(default_factory=lambda: [20.0, 50.0])  # drawn plans [m]
    dive_angle_range: list[float] = field(default_factory=lambda: [8.0, 20.0])  # [deg]

    def check(self) -> None:
        require(self.depth_min_m >= 0, f"scenario.yoyo.depth_min_m must be >= 0 (z is the depth, positive down), "
                f"got {self.depth_min_m}")
        require(self.depth_min_m < self.depth_max_m,
                f"scenario.yoyo.depth_min_m ({self.depth_min_m}) must be < scenario.yoyo.depth_max_m "
                f"({self.depth_max_m})")
        require(0 < self.dive_angle_deg < 60, f"scenario.yoyo.dive_angle_deg must be in (0, 60), got "
                f"{self.dive_angle_deg}")
        require_range("scenario.yoyo.depth_span_range", self.depth_span_range, lo=1e-9)
        require_range("scenario.yoyo.dive_angle_range", self.dive_angle_range, lo=1e-9)
        require(self.dive_angle_range[1] < 60, "scenario.yoyo.dive_angle_range must stay below 60 deg")


@dataclass(frozen=True)
class RandomConfig:
    """Unplanned manoeuvres: yaw and dive rate piecewise constant, switching at exponential times."""

    switch_mean_s: float = 60.0  # mean time between switches [s]
    yaw_rate_max: float = 0.05  # values uniform in [-max, max]
    dive_rate_max: float = 0.1
    depth_range: list[float] = field(default_factory=lambda: [5.0, 100.0])  # dives turn back at these depths

    def check(self) -> None:
        require_positive(self, "scenario.random", ("switch_mean_s",))
        for name in ("yaw_rate_max", "dive_rate_max"):
            require(getattr(self, name) >= 0, f"scenario.random.{name} must be >= 0, got {getattr(self, name)}")
        require_range("scenario.random.depth_range", self.depth_range, lo=0.0)


@dataclass(frozen=True)
class ReplayConfig:
    """A recorded track as the leader (scenario=replay): the file, its units and the cleaning rules (README "A
    recorded leader"; uuvgrukf.config.track reads and cleans, uuvgrukf.sim.replay resamples)."""

    path: str | None = None  # CSV or Parquet: t, x, y, z [, psi, theta] (or t, lat, lon, depth [, heading, pitch])
    latlon: bool = False  # the file holds lat, lon [deg], depth [m]: the tangent plane at the first fix
    angles: AngleUnit = AngleUnit.rad  # unit of psi, theta (heading, pitch); checked, never guessed
    attitude: ReplayAttitude = ReplayAttitude.path
    mode: ReplayMode = ReplayMode.track
    start_s: float = 0.0  # where the run starts, from the track's first sample [s]
    smooth_s: float = 40.0  # the smoother's cut-off period [s]: motion at this period keeps half its amplitude
    max_gap_s: float = 30.0  # longest interval between usable samples that is bridged [s]; longer: refused
    max_speed_mps: float = 3.0  # a sample interval faster than this is a jump [m/s]
    jumps: JumpPolicy = JumpPolicy.smooth
    jump_window_s: float = 300.0  # a smoothed jump is spread over this long before it [s]

    def check(self) -> None:
        require_positive(self, "scenario.replay", ("smooth_s", "max_gap_s", "max_speed_mps", "jump_window_s"))
        require(self.start_s >= 0, f"scenario.replay.start_s must be >= 0, got {self.start_s}")


@dataclass(frozen=True)
class ScenarioConfig:
    kind: ScenarioKind = ScenarioKind.spiral  # the leader's plan
    duration_s: float | None = 1500.0  # simulated time [s] (paper: 1500 s); null: the replayed track's length
    dt: float = 0.1  # control period T [s]; the simulation step
    radius: float = 50.0  # spiral radius R_t [m], MATH S1
    yaw_rate: float = 0.03  # planned yaw rate r [rad/s], MATH S1 (sign = turn direction)
    dive_rate: float = 0.1  # dive rate w_z [m/s], MATH S1
    start: list[float] = field(default_factory=lambda: [0.0, 0.0, 10.0, 0.0])  # leader start x, y, z [m], psi [rad]
    pitch_on_path: bool = True  # theta_1d = -atan(w_z / U); False: theta_1d = 0 (descent by heave)
    speed: float = 1.5  # U [m/s] of every kind but the spiral (whose U = R_t |r|); REMUS-class
    yaw_rate_max: float = 0.05  # |r| the vehicle can turn at [rad/s]: turn radii must be >= speed / this
    yaw_accel_max: float = 0.01  # bound on |r_dot| in the plan's smoothed switches [rad/s^2]
    pitch_rate_max: float = 0.02  # bound on |theta_dot| in the smoothed dive-rate switches [rad/s]
    min_switch_s: float = 2.0  # shortest smoothing of a switch [s]
    lawnmower: LawnmowerConfig = field(default_factory=LawnmowerConfig)
    waypoints: WaypointsConfig = field(default_factory=WaypointsConfig)
    yoyo: YoyoConfig = field(default_factory=YoyoConfig)
    random: RandomConfig = field(default_factory=RandomConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    # initial [x, y, z, theta, psi, u] of each follower (MATH §7); u is surge [m/s]
    followers_init: list[list[float]] = field(
        default_factory=lambda: [[-12.0, -9.0, 12.0, 0.0, 0.0, 1.5], [-6.0, 10.0, 8.0, 0.0, 0.0, 1.5]]
    )

    def __post_init__(self) -> None:
        """``duration_s: null`` (conf/scenario/replay.yaml) becomes the replayed track's length from
        ``scenario.replay.start_s``, so that everything downstream reads a number."""
        if self.duration_s is not None:
            return
        if self.kind is not ScenarioKind.replay:
            raise UserError(f"scenario.duration_s: null (the recorded track's length) needs scenario=replay; set a "
                            f"duration for scenario.kind={self.kind.value}")
        from uuvgrukf.config.track import load_track  # the track decides; config code imports it only here

        track = load_track(self.replay)
        require(self.replay.start_s < track.duration_s,
                f"scenario.replay.start_s ({self.replay.start_s:g} s) is at or past the end of {track.path} "
                f"({track.duration_s:.6g} s long)")
        object.__setattr__(self, "duration_s", track.duration_s - self.replay.start_s)

    @property
    def n_steps(self) -> int:
        """Control steps k = 0 .. K-1 at t = k dt, K = duration / dt: 1500 s -> 15000 steps and 375 broadcasts
        at t = 0, 4, ..., 1496 s (MATH §5)."""
        return max(1, round(self.duration_s / self.dt))

    def check(self) -> None:
        require_positive(self, "scenario", ("duration_s", "dt", "radius", "speed", "yaw_rate_max",
                                            "yaw_accel_max", "pitch_rate_max", "min_switch_s"))
        require(self.dt <= self.duration_s,
                f"scenario.dt ({self.dt}) must not exceed scenario.duration_s ({self.duration_s})")
        require(self.yaw_rate != 0, "scenario.yaw_rate must be non-zero (a spiral needs a turn)")
        require(len(self.start) == 4, f"scenario.start: expected [x, y, z, psi], got {self.start}")
        require(self.start[2] >= 0, f"scenario.start: the start depth z (third value) must be >= 0 (z is the depth, "
                f"positive down), got {self.start[2]}")
        require(all(len(f) == 6 for f in self.followers_init),
                "scenario.followers_init: expected [x, y, z, theta, psi, u] per follower")
        for group in (self.lawnmower, self.waypoints, self.yoyo, self.random, self.replay):
            group.check()
        if self.kind is ScenarioKind.replay:
            self._check_replay()
        r_min = self.speed / self.yaw_rate_max
        for key, radius in (("lawnmower.turn_radius_m", self.lawnmower.turn_radius_m),
                            ("lawnmower.turn_radius_range", self.lawnmower.turn_radius_range[0]),
                            ("waypoints.turn_radius_m", self.waypoints.turn_radius_m),
                            ("waypoints.turn_radius_range", self.waypoints.turn_radius_range[0])):
            require(radius >= r_min - 1e-9,
                    f"scenario.{key} ({radius}) is below the tightest turn scenario.speed / scenario.yaw_rate_max "
                    f"= {r_min:.4g} m")
        require(self.random.yaw_rate_max <= self.yaw_rate_max,
                f"scenario.random.yaw_rate_max ({self.random.yaw_rate_max}) exceeds scenario.yaw_rate_max "
                f"({self.yaw_rate_max})")

    def _check_replay(self) -> None:
        """scenario=replay: the file is read and cleaned now (its refusals name the file, the row and the key),
        and the run must fit inside the track."""
        from uuvgrukf.config.track import load_track

        track = load_track(self.replay)
        end = self.replay.start_s + self.duration_s
        require(end <= track.duration_s + 1e-9,
                f"scenario.duration_s ({self.duration_s:g} s from scenario.replay.start_s = {self.replay.start_s:g} s) "
                f"runs past the end of {track.path} ({track.duration_s:.6g} s long); shorten it, or leave it null "
                f"for the track's length")

    # -- the plan's smoothed switches (uuvgrukf.kernels.plan; uuvgrukf.sim.scenarios builds the plans) ------------

    def switch_time(self, jump: float, bound: float) -> float:
        """The smoothing tau of a switch by ``jump`` whose derivative must stay within ``bound``: |v'| <= 15/8
        |jump| / tau, and never shorter than ``min_switch_s``."""
        return max(self.min_switch_s, SMOOTHSTEP_PEAK * abs(jump) / bound)

    def turn_switch_time(self, radius: float) -> float:
        """tau of a switch between straight flight and a turn of ``radius`` (yaw rate U / radius)."""
        return self.switch_time(self.speed / radius, self.yaw_accel_max)

    def yoyo_min_span(self, angle_deg: float) -> float:
        """The shortest depth span a yo-yo at ``angle_deg`` can fly: a leg between two turnarounds, commanded
        (span + 2 extra) / w_z long, must last one smoothing tau, so span >= (1 - 2 YOYO_OVERSHOOT) w_z tau."""
        w = self.speed * math.tan(math.radians(angle_deg))
        return (1.0 - 2.0 * YOYO_OVERSHOOT) * w * self.switch_time(2 * w, self.pitch_rate_max * self.speed)

    def random_min_segment(self) -> float:
        """d_min of the random plan: its longest switch smoothing (a jump across the whole yaw or dive range), so
        that no two switches overlap."""
        rd = self.random
        return max(self.switch_time(2 * rd.yaw_rate_max, self.yaw_accel_max),
                   self.switch_time(2 * rd.dive_rate_max, self.pitch_rate_max * self.speed))

    def check_plans(self, nominal: str, drawn: set[str]) -> None:
        """Refuse, before anything runs, the values with which a plan cannot be smoothed (its switches would
        overlap or start before t = 0): the nominal values of the ``nominal`` kind and the ranges of the ``drawn``
        ones (each a scenario kind; ``paper`` and ``spiral`` have no switches)."""
        m, w, y = self.lawnmower, self.waypoints, self.yoyo
        if nominal == "lawnmower" or (nominal == "yoyo" and y.legs) or ("yoyo" in drawn and y.legs):
            self._check_legs(m.leg_length_m, m.turn_radius_m, "scenario.lawnmower.leg_length_m",
                             "scenario.lawnmower.turn_radius_m")
        if "lawnmower" in drawn:
            self._check_legs(m.leg_length_range[0], m.turn_radius_range[0], "scenario.lawnmower.leg_length_range",
                             "scenario.lawnmower.turn_radius_range")
        if nominal == "waypoints":
            self._check_waypoint_turns(w.turn_radius_m, "scenario.waypoints.turn_radius_m")
        if "waypoints" in drawn:
            self._check_waypoint_turns(w.turn_radius_range[0], "scenario.waypoints.turn_radius_range")
        if nominal == "yoyo":
            span, least = y.depth_max_m - y.depth_min_m, self.yoyo_min_span(y.dive_angle_deg)
            require(span >= least,
                    f"scenario.yoyo.depth_min_m..depth_max_m: a depth span of {span:.4g} m at "
                    f"scenario.yoyo.dive_angle_deg = {y.dive_angle_deg:.4g} is too short for its smoothed "
                    f"turnarounds (at least {least:.4g} m, their smoothing set by scenario.min_switch_s and "
                    f"scenario.pitch_rate_max): widen the span or lower scenario.yoyo.dive_angle_deg")
        if "yoyo" in drawn:
            least = self.yoyo_min_span(y.dive_angle_range[0])
            require(y.depth_span_range[1] >= least,
                    f"scenario.yoyo.depth_span_range ({y.depth_span_range}): no drawn span fits the smoothed "
                    f"turnarounds even at the lowest angle of scenario.yoyo.dive_angle_range ({least:.4g} m at "
                    f"{y.dive_angle_range[0]:.4g} deg, their smoothing set by scenario.min_switch_s and "
                    f"scenario.pitch_rate_max)")
        if "random" in drawn or nominal == "random":
            d_min = self.random_min_segment()
            require(self.random.switch_mean_s > d_min,
                    f"scenario.random.switch_mean_s ({self.random.switch_mean_s}) must exceed the longest switch "
                    f"smoothing, {d_min:.4g} s (set by scenario.min_switch_s, scenario.yaw_accel_max and "
                    f"scenario.pitch_rate_max over the jumps of scenario.random.yaw_rate_max and dive_rate_max)")

    def _check_legs(self, leg: float, radius: float, leg_key: str, radius_key: str) -> None:
        """Lawnmower legs: every switch (into and out of each turn) is smoothed over tau, so a straight leg must
        last tau (leg >= U tau) and so must a 180-degree turn (pi radius / U >= tau); the tightest case is the
        shortest leg at the smallest radius (tau grows as the radius shrinks)."""
        speed, tau = self.speed, self.turn_switch_time(radius)
        require(leg >= speed * tau,
                f"{leg_key}: a leg of {leg:.4g} m is shorter than a turn's smoothing needs: at least scenario.speed x "
                f"tau = {speed * tau:.4g} m (tau = {tau:.4g} s from scenario.min_switch_s and scenario.yaw_accel_max "
                f"at {radius_key} = {radius:.4g} m)")
        require(math.pi * radius / speed >= tau,
                f"{radius_key}: a 180-degree turn of {radius:.4g} m lasts pi R / scenario.speed = "
                f"{math.pi * radius / speed:.4g} s, shorter than its smoothing tau = {tau:.4g} s "
                f"(scenario.min_switch_s, scenario.yaw_accel_max)")

    def _check_waypoint_turns(self, radius: float, radius_key: str) -> None:
        """Waypoint routes: a leg must last tau (leg <= leg_max_m), and a turn too (an angle below a full circle)."""
        speed, tau = self.speed, self.turn_switch_time(radius)
        require(self.waypoints.leg_max_m >= speed * tau,
                f"scenario.waypoints.leg_max_m ({self.waypoints.leg_max_m:.4g} m) is shorter than a turn's smoothing "
                f"needs: at least scenario.speed x tau = {speed * tau:.4g} m (tau = {tau:.4g} s from "
                f"scenario.min_switch_s and scenario.yaw_accel_max at {radius_key} = {radius:.4g} m)")
        require(speed * tau / radius < 2 * math.pi,
                f"{radius_key}: a turn of {radius:.4g} m would have to last its smoothing tau = {tau:.4g} s, more "
                f"than a full circle (scenario.min_switch_s, scenario.yaw_accel_max)")

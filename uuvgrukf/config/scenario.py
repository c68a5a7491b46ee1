"""The ``scenario`` group: the leader's plan (its kind and the nominal values and ranges of every kind), the
simulated time and the followers' start. Units and symbols in the field comments (MATH S1, §7)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from uuvgrukf.config.rules import require, require_positive, require_range


class ScenarioKind(enum.Enum):
    """The leader's plan (issue: manoeuvre families): the paper's spiral or a survey manoeuvre."""

    spiral = "spiral"
    lawnmower = "lawnmower"
    waypoints = "waypoints"
    yoyo = "yoyo"
    random = "random"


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
        require(self.leg_min_m < self.leg_max_m <= self.box_m,
                f"scenario.waypoints: need leg_min_m < leg_max_m <= box_m, got {self.leg_min_m}, "
                f"{self.leg_max_m}, {self.box_m}")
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
        require(self.yaw_rate_max >= 0 and self.dive_rate_max >= 0,
                "scenario.random.yaw_rate_max and dive_rate_max must be >= 0")
        require_range("scenario.random.depth_range", self.depth_range)


@dataclass(frozen=True)
class ScenarioConfig:
    kind: ScenarioKind = ScenarioKind.spiral  # the leader's plan
    duration_s: float = 1500.0  # simulated time [s] (paper: 1500 s)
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
    # initial [x, y, z, theta, psi, u] of each follower (MATH §7); u is surge [m/s]
    followers_init: list[list[float]] = field(
        default_factory=lambda: [[-12.0, -9.0, 12.0, 0.0, 0.0, 1.5], [-6.0, 10.0, 8.0, 0.0, 0.0, 1.5]]
    )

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
        require(all(len(f) == 6 for f in self.followers_init),
                "scenario.followers_init: expected [x, y, z, theta, psi, u] per follower")
        for group in (self.lawnmower, self.waypoints, self.yoyo, self.random):
            group.check()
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

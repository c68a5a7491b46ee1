"""Typed configuration: plain values, validated once at the CLI edge (DESIGN §10).

The YAML under ``conf/`` mirrors these dataclasses one group per concern. The CLI composes the config with
Hydra, turns it into a plain dict and calls :func:`load`; nothing below the CLI sees a ``DictConfig``.
Units and the paper's symbols are in the field comments (MATH §7 has the values and their provenance).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from uuvgrukf.errors import UserError


class Switching(enum.Enum):
    """Switching term of the sliding-mode law (MATH A3)."""

    sat = "sat"  # boundary layer: sat(s / phi)
    tanh = "tanh"  # smooth: tanh(s / phi)
    sign = "sign"  # the paper-literal sgn(s)


class ChannelKind(enum.Enum):
    bernoulli = "bernoulli"
    gilbert_elliott = "gilbert_elliott"
    none = "none"


class Transition(enum.Enum):
    """KF mean transition: MATH Variant B (``kinematic``) or Variant A (``cv``)."""

    kinematic = "kinematic"
    cv = "cv"


class KFBackendKind(enum.Enum):
    batched = "batched"
    filterpy = "filterpy"


class Features(enum.Enum):
    """GRU features (MATH §6): the paper's z-scored [eta; eta_dot] or heading-frame increments."""

    absolute = "absolute"
    increment = "increment"


ESTIMATORS = ("ideal", "hold", "kf", "gru", "gru_kf")
GRU_ESTIMATORS = ("gru", "gru_kf")


@dataclass(frozen=True)
class ScenarioConfig:
    duration_s: float = 1500.0  # simulated time [s] (paper: 1500 s)
    dt: float = 0.1  # control period T [s]; the simulation step
    radius: float = 50.0  # spiral radius R_t [m], MATH S1
    yaw_rate: float = 0.03  # planned yaw rate r [rad/s], MATH S1 (sign = turn direction)
    dive_rate: float = 0.1  # dive rate w_z [m/s], MATH S1
    start: list[float] = field(default_factory=lambda: [0.0, 0.0, 10.0, 0.0])  # leader start x, y, z [m], psi [rad]
    pitch_on_path: bool = True  # theta_1d = -atan(w_z / (R_t r)); False: theta_1d = 0 (descent by heave)
    # initial [x, y, z, theta, psi, u] of each follower (MATH §7); u is surge [m/s]
    followers_init: list[list[float]] = field(
        default_factory=lambda: [[-12.0, -9.0, 12.0, 0.0, 0.0, 1.5], [-6.0, 10.0, 8.0, 0.0, 0.0, 1.5]]
    )

    @property
    def n_steps(self) -> int:
        """Control steps k = 0 .. K-1 at t = k dt, K = duration / dt: 1500 s -> 15000 steps and 375 broadcasts
        at t = 0, 4, ..., 1496 s (MATH §5)."""
        return max(1, round(self.duration_s / self.dt))


@dataclass(frozen=True)
class FormationConfig:
    distance: float = 10.0  # leader-follower distance L [m], MATH Eq. 31
    angle_deg: float = 30.0  # formation angle beta_f [deg], MATH Eq. 31
    # explicit offsets [rho_x, rho_y, dz] in the leader heading frame [m]; null: the paper's triangle
    offsets: list[list[float]] | None = None

    def offset_array(self) -> list[list[float]]:
        """Follower offsets [rho_x, rho_y, dz]: explicit, or the paper's triangle (MATH Eq. 31)."""
        if self.offsets is not None:
            return [list(o) for o in self.offsets]
        from uuvgrukf.kernels.formation import triangle_offsets

        return triangle_offsets(self.distance, math.radians(self.angle_deg)).tolist()


@dataclass(frozen=True)
class PlantConfig:
    substeps: int = 1  # RK4 sub-steps per control period
    damping: float = 0.1  # velocity-proportional uncertainty coefficient, MATH S2 (Delta = -0.1 eta_dot + ...)
    amplitude: float = 0.05  # amplitude of the slow unmodelled term [m/s^2], MATH S2
    frequency: float = 0.05  # its angular frequency [rad/s], MATH S2
    sin_weights: list[float] = field(default_factory=lambda: [1.0, 0.0, 1.0, 0.1, 0.0])  # MATH S2 pattern
    cos_weights: list[float] = field(default_factory=lambda: [0.0, 1.0, 0.0, 0.0, 0.1])
    phase: float = 0.0  # phase of the unmodelled term [rad] (episode 0: the paper's 0)


@dataclass(frozen=True)
class CurrentConfig:
    enabled: bool = True
    speed: float = 0.3  # mean current speed V_c [m/s], MATH Eq. 3, §7
    variation: float = 0.2  # relative slow variation: V_c(t) = speed (1 + variation sin(omega t))
    variation_frequency: float = 0.01  # omega [rad/s]
    direction_deg: float = 30.0  # horizontal direction beta_c [deg]
    vertical_deg: float = 0.0  # vertical angle alpha_c [deg]
    time_constants_s: list[float] = field(default_factory=lambda: [20.0, 5.0, 5.0])  # 1/K_c per axis [s], §2.6


@dataclass(frozen=True)
class ControllerConfig:
    c1: float = 0.04  # backstepping gain c1, MATH Eq. 10
    k: float = 0.04  # sliding-surface gain k, MATH Eq. 12
    h: float = 3.5  # reaching gain h, MATH Eq. 16
    beta: float = 0.05  # switching gain beta, MATH Eq. 16
    phi: float = 0.05  # boundary layer phi, MATH A3
    switching: Switching = Switching.sat
    centres: list[float] = field(default_factory=lambda: [-2.0, -1.0, 0.0, 1.0, 2.0])  # RBF centres c, Eq. 18
    width: float = 2.0  # RBF width b, Eq. 18
    w0: float = 0.02  # initial RBF weights (FROM-SOURCE)
    gamma: float = 5.0  # adaptation gain gamma, Eq. 27
    sigma: float = 0.0  # sigma-modification leakage (0: the paper's law)
    compensate_current: bool = False  # MATH A4: subtract the modelled d in the control law


@dataclass(frozen=True)
class ChannelConfig:
    kind: ChannelKind = ChannelKind.bernoulli
    loss_rate: float = 0.1  # per packet and follower link (paper: 10 %)
    mean_burst: float = 2.0  # mean burst length [packets], gilbert_elliott only
    broadcast_period_s: float = 4.0  # T_b [s]; an integer multiple of scenario.dt
    # optional positioning noise std on the broadcast [position m, angle rad, speed m/s, rate rad/s]
    noise: list[float] | None = None


@dataclass(frozen=True)
class KalmanConfig:
    transition: Transition = Transition.kinematic
    backend: KFBackendKind = KFBackendKind.batched
    p0: float = 0.01  # P0 = p0 I10, MATH §7
    # process noise per control period, Q diag (position, angle, speed, rate), MATH §7 (Variant B)
    q: list[float] = field(default_factory=lambda: [1e-4, 1e-7, 1e-6, 1e-8])
    q_cv: list[float] = field(default_factory=lambda: [1e-3, 1e-6, 1e-4, 1e-7])  # Variant A's own, larger Q
    r_true: list[float] = field(default_factory=lambda: [1e-6, 1e-10, 1e-8, 1e-12])  # noise-free packet
    r_gru_floor: list[float] = field(default_factory=lambda: [0.25, 1e-4, 2.5e-3, 4e-6])  # floors of R_gru, §7


@dataclass(frozen=True)
class PredictorConfig:
    features: Features = Features.increment
    hidden: int = 128
    layers: int = 1
    window: int = 10  # W samples at the broadcast spacing
    sample_period_s: float = 4.0  # spacing of the GRU samples [s]


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 5
    lr: float = 1e-3
    lr_step: int = 2  # StepLR step_size [epochs]
    lr_gamma: float = 0.1
    batch_size: int = 16
    drop_last: bool = True
    clip: float = 1.0  # per-parameter L2 gradient threshold (MATLAB 'l2norm')
    weight_decay: float = 1e-4  # coupled L2 on weight tensors only
    shuffle: bool = True  # one seeded shuffle ('once')
    # paper preset: train on the first fraction of the paper trajectory's windows, validate on the rest
    single_trajectory: bool = False
    train_fraction: float = 0.8


@dataclass(frozen=True)
class GenerateConfig:
    episodes: int = 64
    splits: list[float] = field(default_factory=lambda: [0.7, 0.15, 0.15])  # train, val, test fractions
    radius: list[float] = field(default_factory=lambda: [30.0, 80.0])  # R_t range [m]
    yaw_rate: list[float] = field(default_factory=lambda: [0.02, 0.04])  # |r| range [rad/s]
    both_directions: bool = False  # draw the turn direction too
    dive_rate: list[float] = field(default_factory=lambda: [0.05, 0.15])  # w_z range [m/s]
    start_xy: list[float] = field(default_factory=lambda: [-100.0, 100.0])  # start x, y range [m]
    start_depth: list[float] = field(default_factory=lambda: [5.0, 30.0])  # z_0 range [m]
    current_speed: list[float] = field(default_factory=lambda: [0.0, 0.5])  # V_c range [m/s]
    plant_phase: list[float] = field(default_factory=lambda: [0.0, 6.283185307179586])  # uncertainty phase


@dataclass(frozen=True)
class MetricsConfig:
    t0_s: float = 100.0  # metrics after the initial transient
    band_position: float = 0.1  # settling bands, ideal communication [m]
    band_position_loss: float = 0.4  # with packet loss [m]
    band_angle: float = 0.02  # [rad]
    band_speed: float = 0.05  # [m/s]
    band_rate: float = 0.01  # [rad/s]


@dataclass(frozen=True)
class EvaluateConfig:
    episodes: int = 20
    estimators: list[str] = field(default_factory=lambda: list(ESTIMATORS))
    save_timeseries: int = 1  # episodes whose full records are written
    chunk_episodes: int | None = None  # run episodes in chunks of this size to bound memory (null: all at once)
    progress: bool = True


@dataclass(frozen=True)
class PathsConfig:
    dataset: str = "data/leader.parquet"
    model: str = "data/models/gru.pt"


@dataclass(frozen=True)
class Config:
    """Everything one stage needs. Every stage composes the same tree so a run's config.yaml is complete."""

    seed: int = 0
    threads: int | None = None  # torch/BLAS threads; null: all cores for a run, 1 per job in parallel sweeps
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    current: CurrentConfig = field(default_factory=CurrentConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)


# ---------------------------------------------------------------------------------------------------------
# dict -> dataclass conversion with key-naming errors


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise UserError(f"{key}: expected a group of keys, got {value!r}")
        return _build(tp, value, key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            choices = ", ".join(m.value for m in tp)
            raise UserError(f"{key}: unknown value {value!r} (choose one of: {choices})") from None
    if origin is list:
        if not isinstance(value, list | tuple):
            raise UserError(f"{key}: expected a list, got {value!r}")
        (item,) = typing.get_args(tp)
        return [_convert(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise UserError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise UserError(f"{key}: expected a finite number, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise UserError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {key}")  # a programming error, not user input


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise UserError(f"unknown config key {where}{unknown[0]}")
    kwargs = {n: _convert(hints[n], data[n], f"{prefix}.{n}" if prefix else n) for n in names if n in data}
    return cls(**kwargs)


def load(data: dict) -> Config:
    """Build and validate a :class:`Config` from a plain (resolved) dict. Raises :class:`UserError`."""
    data = {k: v for k, v in data.items() if k not in ("hydra", "debug", "experiment")}
    cfg = _build(Config, data, "")
    validate(cfg)
    return cfg


def to_dict(cfg: Any) -> dict:
    """Plain, YAML-safe dict of a config dataclass (enums as their values)."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


# ---------------------------------------------------------------------------------------------------------
# validation (ranges and cross-field conditions)


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise UserError(message)


def _range2(key: str, r: list[float], lo: float | None = None) -> None:
    _require(len(r) == 2 and r[0] <= r[1], f"{key}: expected a range [low, high] with low <= high, got {r}")
    if lo is not None:
        _require(r[0] >= lo, f"{key}: values must be >= {lo}, got {r}")


def validate(cfg: Config) -> None:
    s, c, ch, k, p, t, g, ev = (
        cfg.scenario, cfg.controller, cfg.channel, cfg.kalman, cfg.predictor, cfg.train, cfg.generate,
        cfg.evaluate,
    )
    _require(s.duration_s > 0, f"scenario.duration_s must be > 0, got {s.duration_s}")
    _require(s.dt > 0, f"scenario.dt must be > 0, got {s.dt}")
    _require(s.dt <= s.duration_s, f"scenario.dt ({s.dt}) must not exceed scenario.duration_s ({s.duration_s})")
    _require(s.radius > 0, f"scenario.radius must be > 0, got {s.radius}")
    _require(s.yaw_rate != 0, "scenario.yaw_rate must be non-zero (a spiral needs a turn)")
    _require(len(s.start) == 4, f"scenario.start: expected [x, y, z, psi], got {s.start}")
    offsets = cfg.formation.offset_array()
    _require(len(offsets) >= 1 and all(len(o) == 3 for o in offsets),
             "formation.offsets: expected a list of [rho_x, rho_y, dz] per follower")
    _require(len(s.followers_init) == len(offsets),
             f"scenario.followers_init has {len(s.followers_init)} entries but the formation has "
             f"{len(offsets)} followers")
    _require(all(len(f) == 6 for f in s.followers_init),
             "scenario.followers_init: expected [x, y, z, theta, psi, u] per follower")
    _require(cfg.plant.substeps >= 1, f"plant.substeps must be >= 1, got {cfg.plant.substeps}")
    _require(len(cfg.plant.sin_weights) == 5 and len(cfg.plant.cos_weights) == 5,
             "plant.sin_weights and plant.cos_weights need 5 entries")
    _require(len(cfg.current.time_constants_s) == 3 and all(x > 0 for x in cfg.current.time_constants_s),
             "current.time_constants_s: expected 3 positive values")
    _require(cfg.current.speed >= 0, f"current.speed must be >= 0, got {cfg.current.speed}")
    for name in ("c1", "k", "h", "beta", "phi", "width", "gamma"):
        _require(getattr(c, name) > 0, f"controller.{name} must be > 0, got {getattr(c, name)}")
    _require(c.sigma >= 0, f"controller.sigma must be >= 0, got {c.sigma}")
    _require(c.h * (c.c1 + c.k) > 0.25,
             f"controller gains violate the stability condition h*(c1 + k) > 1/4 (MATH Eq. 17): "
             f"h*(c1 + k) = {c.h * (c.c1 + c.k):.4g}")
    _require(len(c.centres) >= 1, "controller.centres must not be empty")
    _require(0.0 <= ch.loss_rate <= 1.0, f"channel.loss_rate must be in [0, 1], got {ch.loss_rate}")
    if ch.kind is ChannelKind.gilbert_elliott:
        _require(ch.loss_rate < 1.0, "channel.loss_rate must be < 1 for gilbert_elliott")
        _require(ch.mean_burst >= 1.0, f"channel.mean_burst must be >= 1, got {ch.mean_burst}")
        _require(ch.loss_rate <= ch.mean_burst * (1 - ch.loss_rate) + 1e-12,
                 f"channel.loss_rate={ch.loss_rate} is unreachable with channel.mean_burst={ch.mean_burst}")
    _require(ch.broadcast_period_s > 0, f"channel.broadcast_period_s must be > 0, got {ch.broadcast_period_s}")
    ratio = ch.broadcast_period_s / s.dt
    _require(abs(ratio - round(ratio)) < 1e-6 * max(1.0, ratio),
             f"channel.broadcast_period_s ({ch.broadcast_period_s}) must be an integer multiple of "
             f"scenario.dt ({s.dt})")
    if ch.noise is not None:
        _require(len(ch.noise) == 4 and all(x >= 0 for x in ch.noise),
                 "channel.noise: expected 4 non-negative std values (position, angle, speed, rate)")
    for name in ("q", "q_cv", "r_true", "r_gru_floor"):
        v = getattr(k, name)
        _require(len(v) == 4 and all(x > 0 for x in v), f"kalman.{name}: expected 4 positive values")
    _require(k.p0 > 0, f"kalman.p0 must be > 0, got {k.p0}")
    _require(p.hidden >= 1 and p.layers >= 1, "predictor.hidden and predictor.layers must be >= 1")
    _require(p.window >= 1, f"predictor.window must be >= 1, got {p.window}")
    _require(p.sample_period_s > 0, f"predictor.sample_period_s must be > 0, got {p.sample_period_s}")
    ratio = p.sample_period_s / s.dt
    _require(abs(ratio - round(ratio)) < 1e-6 * max(1.0, ratio),
             f"predictor.sample_period_s ({p.sample_period_s}) must be an integer multiple of scenario.dt")
    _require(t.epochs >= 1, f"train.epochs must be >= 1, got {t.epochs}")
    _require(t.lr > 0, f"train.lr must be > 0, got {t.lr}")
    _require(t.batch_size >= 1, f"train.batch_size must be >= 1, got {t.batch_size}")
    _require(t.lr_step >= 1, f"train.lr_step must be >= 1, got {t.lr_step}")
    _require(t.clip > 0, f"train.clip must be > 0, got {t.clip}")
    _require(0 < t.train_fraction < 1, f"train.train_fraction must be in (0, 1), got {t.train_fraction}")
    _require(g.episodes >= 1, f"generate.episodes must be >= 1, got {g.episodes}")
    _require(len(g.splits) == 3 and all(x >= 0 for x in g.splits) and sum(g.splits) > 0,
             f"generate.splits: expected 3 non-negative fractions (train, val, test), got {g.splits}")
    for name in ("radius", "yaw_rate", "dive_rate", "start_xy", "start_depth", "current_speed", "plant_phase"):
        _range2(f"generate.{name}", getattr(g, name))
    _require(g.radius[0] > 0 and g.yaw_rate[0] > 0, "generate.radius and generate.yaw_rate must be > 0")
    _require(g.current_speed[0] >= 0, "generate.current_speed must be >= 0")
    _require(0 <= cfg.metrics.t0_s < s.duration_s,
             f"metrics.t0_s ({cfg.metrics.t0_s}) must be in [0, scenario.duration_s = {s.duration_s})")
    _require(ev.episodes >= 1, f"evaluate.episodes must be >= 1, got {ev.episodes}")
    _require(len(ev.estimators) >= 1, "evaluate.estimators must name at least one estimator")
    for e in ev.estimators:
        _require(e in ESTIMATORS, f"evaluate.estimators: unknown estimator {e!r} (choose from {', '.join(ESTIMATORS)})")
    _require(len(set(ev.estimators)) == len(ev.estimators), "evaluate.estimators: duplicate estimator names")
    _require(ev.save_timeseries >= 0, "evaluate.save_timeseries must be >= 0")
    _require(ev.chunk_episodes is None or ev.chunk_episodes >= 1, "evaluate.chunk_episodes must be >= 1 or null")
    _require(cfg.threads is None or cfg.threads >= 1, f"threads must be >= 1 or null, got {cfg.threads}")

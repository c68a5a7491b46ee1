"""The config groups: one frozen dataclass per concern, each with the checks that concern only itself.

The YAML under ``conf/<group>/`` mirrors these dataclasses and holds the same defaults (a test compares them
key by key). Units and the paper's symbols are in the field comments (MATH §7 has the values and their
provenance). ``check()`` raises :class:`UserError` naming the key; rules across groups are in
:func:`uuvgrukf.config.checks.check_across_groups`.
"""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass, field

from uuvgrukf.config.channel import ChannelConfig, ChannelKind, Fading, MacKind, Modulation  # noqa: F401 (re-exported)
from uuvgrukf.config.learning import PredictorConfig, TrainConfig
from uuvgrukf.config.rules import require, require_positive, require_range
from uuvgrukf.config.scenario import ScenarioConfig


class Switching(enum.Enum):
    """Switching term of the sliding-mode law (MATH A3)."""

    sat = "sat"  # boundary layer: sat(s / phi)
    tanh = "tanh"  # smooth: tanh(s / phi)
    sign = "sign"  # the paper-literal sgn(s)


class HoldRates(enum.Enum):
    """What ``hold`` gives between packets: the last packet as it came (``packet``, velocities and rates
    included) or its pose as a stopped leader (``stopped``, every rate zero)."""

    packet = "packet"
    stopped = "stopped"


class Transition(enum.Enum):
    """KF mean transition: MATH Variant B (``kinematic``) or Variant A (``cv``)."""

    kinematic = "kinematic"
    cv = "cv"


class KFBackendKind(enum.Enum):
    """Which implementation runs the KF: the batched numpy kernel or one filterpy filter per row."""

    batched = "batched"
    filterpy = "filterpy"


class LeaderMode(enum.Enum):
    """``nominal``: every evaluate episode flies the scenario's plan; ``drawn``: each draws its own."""

    nominal = "nominal"
    drawn = "drawn"


FAMILIES = ("paper", "lawnmower", "waypoints", "yoyo", "random")  # generate.families; paper = drawn spirals
ESTIMATORS = ("ideal", "hold", "kf", "gru", "gru_kf", "hybrid", "imm")  # every estimator evaluate knows
PAPER_ESTIMATORS = ("ideal", "hold", "kf", "gru", "gru_kf")  # the default comparison (the paper's five)
GRU_ESTIMATORS = ("gru", "gru_kf", "hybrid")


@dataclass(frozen=True)
class FormationConfig:
    distance: float = 10.0  # leader-follower distance L [m], MATH Eq. 31
    angle_deg: float = 30.0  # formation angle beta_f [deg], MATH Eq. 31
    # explicit offsets [rho_x, rho_y, dz] in the leader heading frame [m]; null: the paper's triangle
    offsets: list[list[float]] | None = None

    @property
    def n_followers(self) -> int:
        return 2 if self.offsets is None else len(self.offsets)

    def check(self) -> None:
        require(math.isfinite(self.distance) and self.distance > 0,
                f"formation.distance must be > 0 and finite (the leader-follower spacing L [m]), got {self.distance}")
        if self.offsets is not None:
            require(len(self.offsets) >= 1 and all(len(o) == 3 for o in self.offsets),
                    "formation.offsets: expected a list of [rho_x, rho_y, dz] per follower")


class PlantKind(enum.Enum):
    """The vehicle model (MATH §2.6): the feedback-linearised double integrator or the hydrodynamic model."""

    fl = "fl"  # Mode FL, MATH Eq. 6 (conf/plant/fl.yaml, the default)
    hydro = "hydro"  # Mode NL, MATH Eq. 1-5 driven through Eq. 2 (conf/plant/hydro.yaml)


class ThrustHold(enum.Enum):
    """What a control period holds under plant=hydro: the thrust tau (a digital controller's zero-order hold) or
    u_lin, the law re-evaluated at every RK4 stage (continuous linearisation, mode FL's assumption)."""

    tau = "tau"
    u_lin = "u_lin"


MAX_SUBSTEPS = 100  # plant.substeps: RK4 at dt / 100 (1 ms at the paper's dt) is far past converged (1 and 10 agree)


@dataclass(frozen=True)
class PlantConfig:
    kind: PlantKind = PlantKind.fl  # select with plant=fl | plant=hydro (each file sets its kind)
    substeps: int = 1  # RK4 sub-steps per control period
    damping: float = 0.1  # velocity-proportional uncertainty coefficient, MATH S2 (Delta = -0.1 eta_dot + ...)
    amplitude: float = 0.05  # amplitude of the slow unmodelled term [m/s^2], MATH S2
    frequency: float = 0.05  # its angular frequency [rad/s], MATH S2
    sin_weights: list[float] = field(default_factory=lambda: [1.0, 0.0, 1.0, 0.1, 0.0])  # MATH S2 pattern
    cos_weights: list[float] = field(default_factory=lambda: [0.0, 1.0, 0.0, 0.0, 0.1])
    phase: float = 0.0  # phase of the unmodelled term [rad] (episode 0: the paper's 0)
    # plant=hydro only (conf/plant/hydro.yaml documents each default's source):
    mismatch: float = 0.0  # true = nominal x (1 + delta), delta ~ U(-mismatch, mismatch) per episode and vehicle
    tau_max: list[float] | None = None  # |tau| limit per DOF [X N, Y N, Z N, M N m, N N m]; null: unlimited
    tau_rate_max: list[float] | None = None  # |d tau / dt| limit per DOF [N/s, ..., N m/s]; null: unlimited
    hold: ThrustHold = ThrustHold.tau  # what a control period holds (ThrustHold)
    munk: bool = False  # keep the Munk moments in C(nu) (Fossen's remus100 drops them: no lift in the model)

    def check(self) -> None:
        require(1 <= self.substeps <= MAX_SUBSTEPS,
                f"plant.substeps must be in [1, {MAX_SUBSTEPS}], got {self.substeps} (each sub-step is one more RK4 "
                f"step of every vehicle per control period: the run takes that many times as long)")
        require(len(self.sin_weights) == 5 and len(self.cos_weights) == 5,
                "plant.sin_weights and plant.cos_weights need 5 entries")
        require(0.0 <= self.mismatch < 1.0, f"plant.mismatch must be in [0, 1), got {self.mismatch}")
        for key in ("tau_max", "tau_rate_max"):
            v = getattr(self, key)
            require(v is None or (len(v) == 5 and all(x > 0 for x in v)),
                    f"plant.{key}: expected null or 5 positive values (surge, sway, heave, pitch, yaw), got {v}")
        require(self.tau_rate_max is None or self.hold is ThrustHold.tau,
                "plant.tau_rate_max needs plant.hold=tau (a rate limit acts between held thrusts)")
        if self.kind is PlantKind.fl:
            fl = PlantConfig()
            for key in ("mismatch", "tau_max", "tau_rate_max", "hold", "munk"):
                require(getattr(self, key) == getattr(fl, key),
                        f"plant.{key} applies to plant=hydro only (plant=fl applies u_lin exactly; its model "
                        f"uncertainty is plant.damping and plant.amplitude)")


@dataclass(frozen=True)
class GaussMarkovConfig:
    """One component of a current that wanders (``current=gauss_markov``, issue 23): the first-order Gauss-Markov
    process x_dot = -mu (x - mean) + sigma w(t) clipped to [min, max] (UUV Simulator's model), integrated exactly
    per control step; stationary standard deviation sigma / sqrt(2 mu), correlation time 1 / mu."""

    mean: float = 0.0  # [unit]
    sigma: float = 0.0  # noise intensity [unit / sqrt(s)] (0: constant at the mean)
    mu: float = 0.0  # decay rate [1/s] (0: a bounded random walk started at the mean)
    min: float = 0.0  # bounds [unit]
    max: float = 0.0

    def check(self, key: str) -> None:
        require(self.sigma >= 0, f"{key}.sigma must be >= 0 (the process's noise intensity), got {self.sigma}")
        require(self.mu >= 0, f"{key}.mu must be >= 0 (the process's decay rate, 1 / correlation time), got {self.mu}")
        require(self.min <= self.max, f"{key}.min ({self.min}) must be <= {key}.max ({self.max})")
        require(self.min <= self.mean <= self.max,
                f"{key}.mean ({self.mean}) must lie within [{key}.min, {key}.max] = [{self.min}, {self.max}]")


CURRENT_COMPONENTS = ("speed", "direction_deg", "vertical_deg")


@dataclass(frozen=True)
class CurrentConfig:
    enabled: bool = True
    # V_c [m/s], beta_c and alpha_c [deg] (MATH Eq. 3, §7): each a constant (the paper's) or a Gauss-Markov process
    # {mean, sigma, mu, min, max} (conf/current/gauss_markov.yaml); any process makes the current a Gauss-Markov one
    speed: float | GaussMarkovConfig = 0.3  # mean current speed V_c [m/s]
    variation: float = 0.2  # relative slow variation: V_c(t) = speed (1 + variation sin(omega t))
    variation_frequency: float = 0.01  # omega [rad/s]
    direction_deg: float | GaussMarkovConfig = 30.0  # horizontal direction beta_c [deg]
    vertical_deg: float | GaussMarkovConfig = 0.0  # vertical angle alpha_c [deg]
    time_constants_s: list[float] = field(default_factory=lambda: [20.0, 5.0, 5.0])  # 1/K_c per axis [s], §2.6
    # the speed scaled by depth: [[depth_m, factor], ...], depths increasing, linear between them and constant
    # beyond the ends; each vehicle feels the current at its own depth (null: the same at every depth)
    profile: list[list[float]] | None = None

    @property
    def model(self) -> str:
        """``gauss_markov`` when any component is a process, else ``paper``."""
        wanders = any(isinstance(getattr(self, c), GaussMarkovConfig) for c in CURRENT_COMPONENTS)
        return "gauss_markov" if wanders else "paper"

    def mean(self, component: str) -> float:
        """A component's constant value or its process's mean."""
        v = getattr(self, component)
        return v.mean if isinstance(v, GaussMarkovConfig) else float(v)

    def check(self) -> None:
        require(len(self.time_constants_s) == 3 and all(x > 0 for x in self.time_constants_s),
                "current.time_constants_s: expected 3 positive values")
        for c in CURRENT_COMPONENTS:
            v = getattr(self, c)
            if isinstance(v, GaussMarkovConfig):
                v.check(f"current.{c}")
        if isinstance(self.speed, GaussMarkovConfig):
            require(self.speed.min >= 0, f"current.speed.min must be >= 0 (a speed), got {self.speed.min}")
        else:
            require(self.speed >= 0, f"current.speed must be >= 0, got {self.speed}")
        if self.profile is not None:
            p = self.profile
            require(len(p) >= 1 and all(len(row) == 2 for row in p),
                    f"current.profile: expected null or a non-empty list of [depth_m, factor] pairs, got {p}")
            require(all(b[0] > a[0] for a, b in itertools.pairwise(p)),
                    f"current.profile: the depths must increase strictly, got {[row[0] for row in p]}")
            require(all(row[1] >= 0 for row in p),
                    f"current.profile: the factors must be >= 0 (they scale the speed), got {[row[1] for row in p]}")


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
    rbf: bool = True  # the RBF compensation Delta_hat of Eq. 20-21, 27; false: the ablation without it

    def check(self) -> None:
        require_positive(self, "controller", ("c1", "k", "h", "beta", "phi", "width", "gamma"))
        require(self.sigma >= 0, f"controller.sigma must be >= 0, got {self.sigma}")
        require(self.h * (self.c1 + self.k) > 0.25,
                f"controller gains violate the stability condition h*(c1 + k) > 1/4 (MATH Eq. 17): "
                f"h*(c1 + k) = {self.h * (self.c1 + self.k):.4g}")
        require(len(self.centres) >= 1, "controller.centres must not be empty")


@dataclass(frozen=True)
class KalmanConfig:
    transition: Transition = Transition.kinematic
    backend: KFBackendKind = KFBackendKind.batched
    p0: float = 0.01  # P0 = p0 I10, MATH §7
    # process noise per control period, Q diag (position, angle, speed, rate), MATH §7 (Variant B)
    q: list[float] = field(default_factory=lambda: [1e-4, 1e-7, 1e-6, 1e-8])
    q_cv: list[float] = field(default_factory=lambda: [4e-3, 1e-6, 1e-3, 1e-8])  # Variant A's own, larger Q
    r_true: list[float] = field(default_factory=lambda: [1e-6, 1e-10, 1e-8, 1e-12])  # noise-free packet
    # floors of R_gru (MATH §7); evaluate adds channel.noise^2, so R_gru never falls below the packet noise
    r_gru_floor: list[float] = field(default_factory=lambda: [0.25, 1e-4, 2.5e-3, 4e-6])
    # coasting rule: beyond this long without a received packet the estimate is a stopped leader: its pose
    # holds and its velocities and rates are zero (null: extrapolate without bound)
    max_coast_s: float | None = 60.0
    hold: HoldRates = HoldRates.packet  # the hold estimator: the last packet as it came, or stopped at its pose
    # a delayed packet (channel.delay_s, channel=acoustic) is fused at its stamp: predict to t_s, update, predict
    # to the arrival (MATH §12.3); false: fused as if measured at its arrival (the naive treatment, an ablation)
    delay_compensation: bool = True
    # the imm estimator (uuvgrukf.estimators.imm): one mode per model (kinematic = Variant B, cv = Variant A)
    imm_models: list[str] = field(default_factory=lambda: ["kinematic", "cv"])
    # Q diag per mode, 4 values each (null: q for kinematic, q_cv for cv); default: cv is the quiet straight-line
    # mode at half the kinematic Q (tuned on drawn manoeuvres, seeds 1 and 2; q_cv made the imm 34-87 % worse)
    imm_q: list[list[float]] | None = field(default_factory=lambda: [[1e-4, 1e-7, 1e-6, 1e-8],
                                                                     [5e-5, 5e-8, 5e-7, 5e-9]])
    imm_switch: float = 0.2  # probability of leaving the current mode per IMM cycle (one broadcast period)
    imm_mu0: list[float] | None = None  # initial mode probabilities (normalised); null: uniform

    def check(self) -> None:
        for name in ("q", "q_cv", "r_true", "r_gru_floor"):
            v = getattr(self, name)
            require(len(v) == 4 and all(x > 0 for x in v), f"kalman.{name}: expected 4 positive values")
        require(self.p0 > 0, f"kalman.p0 must be > 0, got {self.p0}")
        require(self.max_coast_s is None or self.max_coast_s >= 0,
                f"kalman.max_coast_s must be >= 0 or null, got {self.max_coast_s}")
        n = len(self.imm_models)
        require(n >= 1 and all(m in ("kinematic", "cv") for m in self.imm_models),
                f"kalman.imm_models: expected one or more of kinematic, cv, got {self.imm_models}")
        require(self.imm_q is None or (len(self.imm_q) == n and all(len(q) == 4 and all(x > 0 for x in q)
                                                                    for q in self.imm_q)),
                f"kalman.imm_q: expected null or {n} lists (one per kalman.imm_models) of 4 positive values")
        require(0 < self.imm_switch < 1 or (n == 1 and self.imm_switch == 0),
                f"kalman.imm_switch must be in (0, 1), got {self.imm_switch}")
        require(self.imm_mu0 is None or (len(self.imm_mu0) == n and all(p > 0 for p in self.imm_mu0)),
                f"kalman.imm_mu0: expected null or {n} positive values (one per kalman.imm_models)")


@dataclass(frozen=True)
class GenerateConfig:
    episodes: int = 64
    splits: list[float] = field(default_factory=lambda: [0.7, 0.15, 0.15])  # train, val, test fractions
    radius: list[float] = field(default_factory=lambda: [30.0, 80.0])  # R_t range [m]
    yaw_rate: list[float] = field(default_factory=lambda: [0.02, 0.04])  # |r| range [rad/s]
    both_directions: bool = True  # draw the turn direction too (left and right spirals)
    dive_rate: list[float] = field(default_factory=lambda: [0.05, 0.15])  # w_z range [m/s]
    start_xy: list[float] = field(default_factory=lambda: [-100.0, 100.0])  # start x, y range [m]
    start_depth: list[float] = field(default_factory=lambda: [5.0, 30.0])  # z_0 range [m]
    # V_c range [m/s] (the direction uniform); under a Gauss-Markov current the range of each episode's speed
    # process mean (within current.speed.min/max), the direction process's mean uniform, its realisation the episode's
    current_speed: list[float] = field(default_factory=lambda: [0.0, 0.5])
    plant_phase: list[float] = field(default_factory=lambda: [0.0, 2 * math.pi])  # uncertainty phase
    # leader families mixed in the dataset (paper: spirals drawn from the ranges above; the others from
    # scenario.<family>); episodes are shared out evenly and each split is stratified by family
    families: list[str] = field(default_factory=lambda: ["paper"])
    # recorded tracks (a glob of CSV or Parquet files, scenario.replay's columns and cleaning rules): the family
    # ``replay`` cuts windows of scenario.duration_s from them (uuvgrukf.sim.replay)
    tracks: str | None = None

    def check(self) -> None:
        require(self.episodes >= 1, f"generate.episodes must be >= 1, got {self.episodes}")
        require(len(self.families) >= 1, "generate.families must name at least one family")
        for f in self.families:
            require(f in FAMILIES or f == "replay",
                    f"generate.families: unknown family {f!r} (choose from {', '.join(FAMILIES)}, replay)")
        require(self.tracks is None or "replay" in self.families,
                f"generate.tracks ({self.tracks!r}) is set but generate.families has no replay: add it, e.g. "
                f"\"generate.families=[replay]\"")
        require("replay" not in self.families or self.tracks is not None,
                "generate.families: replay needs recorded tracks, generate.tracks=GLOB (CSV or Parquet files)")
        require(len(set(self.families)) == len(self.families), "generate.families: duplicate family names")
        require(len(self.splits) == 3 and all(x >= 0 for x in self.splits) and sum(self.splits) > 0,
                f"generate.splits: expected 3 non-negative fractions (train, val, test), got {self.splits}")
        for name in ("radius", "yaw_rate", "dive_rate", "start_xy", "start_depth", "current_speed", "plant_phase"):
            require_range(f"generate.{name}", getattr(self, name))
        require(self.radius[0] > 0 and self.yaw_rate[0] > 0, "generate.radius and generate.yaw_rate must be > 0")
        require(self.current_speed[0] >= 0, "generate.current_speed must be >= 0")
        require(self.start_depth[0] >= 0, f"generate.start_depth must be >= 0 (z is the depth, positive down), got "
                f"{self.start_depth}")


@dataclass(frozen=True)
class MetricsConfig:
    t0_s: float = 100.0  # metrics after the initial transient
    band_position: float = 0.1  # settling bands, ideal communication [m]
    band_position_loss: float = 0.4  # with packet loss [m]
    band_angle: float = 0.02  # [rad]
    band_speed: float = 0.05  # [m/s]
    band_rate: float = 0.01  # [rad/s]

    def check(self) -> None:
        require(self.t0_s >= 0, f"metrics.t0_s must be >= 0, got {self.t0_s}")


@dataclass(frozen=True)
class EvaluateConfig:
    episodes: int = 20
    estimators: list[str] = field(default_factory=lambda: list(PAPER_ESTIMATORS))
    leader: LeaderMode = LeaderMode.nominal  # drawn: each episode draws its own plan from scenario's ranges
    save_timeseries: int = 1  # episodes whose full records are written
    chunk_episodes: int | None = None  # run episodes in chunks of this size to bound memory (null: all at once)
    progress: bool = True

    def check(self) -> None:
        require(self.episodes >= 1, f"evaluate.episodes must be >= 1, got {self.episodes}")
        require(len(self.estimators) >= 1, "evaluate.estimators must name at least one estimator")
        for e in self.estimators:
            require(e in ESTIMATORS,
                    f"evaluate.estimators: unknown estimator {e!r} (choose from {', '.join(ESTIMATORS)})")
        require(len(set(self.estimators)) == len(self.estimators), "evaluate.estimators: duplicate estimator names")
        require(self.save_timeseries >= 0, "evaluate.save_timeseries must be >= 0")
        require(self.chunk_episodes is None or self.chunk_episodes >= 1, "evaluate.chunk_episodes must be >= 1 or null")


class SimBackend(enum.Enum):
    """Which implementation runs the time loop: the compiled numba kernel or the numpy reference."""

    numba = "numba"
    numpy = "numpy"


@dataclass(frozen=True)
class SimConfig:
    """How the rollout runs (issue 13); the results do not depend on it beyond rounding (1e-12, tested)."""

    backend: SimBackend = SimBackend.numba

    def check(self) -> None:
        pass


@dataclass(frozen=True)
class PathsConfig:
    dataset: str = "data/leader.parquet"
    model: str = "data/models/gru.pt"

    def check(self) -> None:
        require(bool(self.dataset) and bool(self.model), "paths.dataset and paths.model must not be empty")


@dataclass(frozen=True)
class Config:
    """Everything one stage needs. Every stage composes the same tree so a run's config.yaml is complete."""

    seed: int = 0  # root of every random stream (uuvgrukf.streams); a non-negative integer
    threads: int | None = None  # torch/BLAS/loop threads; null: the physical cores of the affinity, 1 per parallel job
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
    sim: SimConfig = field(default_factory=SimConfig)

    def check(self) -> None:
        require(self.seed >= 0, f"seed must be a non-negative integer, got {self.seed}")
        require(self.threads is None or self.threads >= 1, f"threads must be >= 1 or null, got {self.threads}")

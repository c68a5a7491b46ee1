"""Params built once from config (STYLE rule 1): frozen arrays the time loop reads, never writes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uuvgrukf.config import Config, FormationConfig
from uuvgrukf.kernels.controller import ControllerParams
from uuvgrukf.kernels.current import make_current
from uuvgrukf.kernels.formation import triangle_offsets
from uuvgrukf.kernels.kinematics import body_to_ned
from uuvgrukf.kernels.plant import PlantParams
from uuvgrukf.kernels.reference import SpiralPlan, plan_at

EPISODE_FIELDS = (
    "radius", "yaw_rate", "dive_rate", "x0", "y0", "z0", "psi0", "current_speed", "current_direction",
    "plant_phase",
)


@dataclass(frozen=True)
class Episodes:
    """Per-episode scenario parameters, each ``(B,)`` (the drawn columns of the dataset's episode table)."""

    radius: np.ndarray
    yaw_rate: np.ndarray
    dive_rate: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    z0: np.ndarray
    psi0: np.ndarray
    current_speed: np.ndarray
    current_direction: np.ndarray  # [rad]
    plant_phase: np.ndarray

    @property
    def size(self) -> int:
        return int(self.radius.shape[0])

    def tile(self, reps: int) -> Episodes:
        """Repeat the whole block ``reps`` times (row ``s * B + b`` is episode ``b``)."""
        return Episodes(**{f: np.tile(getattr(self, f), reps) for f in EPISODE_FIELDS})

    def as_columns(self) -> dict[str, np.ndarray]:
        return {f: getattr(self, f) for f in EPISODE_FIELDS}


def formation_offsets(formation: FormationConfig) -> np.ndarray:
    """Follower offsets [rho_x, rho_y, dz] ``(F, 3)``: explicit, or the paper's triangle (MATH Eq. 31)."""
    if formation.offsets is not None:
        return np.asarray(formation.offsets, float).reshape(-1, 3)
    return triangle_offsets(formation.distance, math.radians(formation.angle_deg))


def paper_episodes(cfg: Config, n: int = 1) -> Episodes:
    """``n`` copies of the configured (by default the paper's, MATH §7) scenario."""
    s = cfg.scenario
    one = {
        "radius": s.radius, "yaw_rate": s.yaw_rate, "dive_rate": s.dive_rate,
        "x0": s.start[0], "y0": s.start[1], "z0": s.start[2], "psi0": s.start[3],
        "current_speed": cfg.current.speed if cfg.current.enabled else 0.0,
        "current_direction": math.radians(cfg.current.direction_deg), "plant_phase": cfg.plant.phase,
    }
    return Episodes(**{k: np.full(n, float(v)) for k, v in one.items()})


@dataclass(frozen=True)
class SimParams:
    dt: float
    n_steps: int
    plan: SpiralPlan
    plant: PlantParams
    controller: ControllerParams
    offsets: np.ndarray  # (F, 3) follower offsets [rho_x, rho_y, dz]
    compensate_current: bool

    @property
    def n_vehicles(self) -> int:
        return 1 + self.offsets.shape[0]

    @property
    def batch(self) -> int:
        return int(self.plan.radius.shape[0])


def build_params(cfg: Config, episodes: Episodes, with_followers: bool = True) -> SimParams:
    """Everything the rollout needs, for the rows of ``episodes``."""
    c, cur, pl = cfg.controller, cfg.current, cfg.plant
    plan = SpiralPlan(
        radius=episodes.radius, yaw_rate=episodes.yaw_rate, dive_rate=episodes.dive_rate,
        x0=episodes.x0, y0=episodes.y0, z0=episodes.z0, psi0=episodes.psi0,
        pitch_on_path=cfg.scenario.pitch_on_path,
    )
    current = None
    if cur.enabled:
        current = make_current(
            speed=episodes.current_speed, direction=episodes.current_direction,
            vertical=np.full(episodes.size, math.radians(cur.vertical_deg)),
            variation=cur.variation, frequency=cur.variation_frequency,
            gains=1.0 / np.asarray(cur.time_constants_s, dtype=float),
        )
    plant = PlantParams(
        damping=pl.damping, amplitude=pl.amplitude, frequency=pl.frequency,
        sin_weights=np.asarray(pl.sin_weights, float), cos_weights=np.asarray(pl.cos_weights, float),
        phase=episodes.plant_phase, current=current, substeps=pl.substeps,
    )
    controller = ControllerParams(
        c1=c.c1, k=c.k, h=c.h, beta=c.beta, phi=c.phi, switching=c.switching.value,
        centres=np.asarray(c.centres, float), width=c.width, gamma=c.gamma, sigma=c.sigma, dt=cfg.scenario.dt,
        w0=c.w0,
    )
    offsets = formation_offsets(cfg.formation) if with_followers else np.zeros((0, 3))
    return SimParams(
        dt=cfg.scenario.dt, n_steps=cfg.scenario.n_steps, plan=plan, plant=plant, controller=controller,
        offsets=offsets, compensate_current=c.compensate_current,
    )


def initial_state(cfg: Config, params: SimParams) -> tuple[np.ndarray, np.ndarray]:
    """(eta, eta_dot) at t = 0, ``(B, N, 5)``: the leader at the plan start with theta = 0 and surge U
    (MATH §7: "yaw, surge u, remaining states 0"), the followers from ``scenario.followers_init``."""
    B, N = params.batch, params.n_vehicles
    eta0 = np.zeros((B, N, 5))
    nu0 = np.zeros((B, N, 5))
    eta_plan, _, _ = plan_at(params.plan, 0.0)
    eta0[:, 0, :3] = eta_plan[:, :3]
    eta0[:, 0, 4] = eta_plan[:, 4]
    nu0[:, 0, 0] = params.plan.speed
    for i, f in enumerate(cfg.scenario.followers_init[: N - 1], start=1):
        eta0[:, i] = f[:5]
        nu0[:, i, 0] = f[5]
    return eta0, body_to_ned(eta0, nu0)

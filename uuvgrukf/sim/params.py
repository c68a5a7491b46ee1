"""Params built once from config (STYLE rule 1): frozen arrays the time loop reads, never writes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uuvgrukf.config import Config, FormationConfig, ScenarioKind
from uuvgrukf.config.groups import CURRENT_COMPONENTS, GaussMarkovConfig, PlantKind, ThrustHold
from uuvgrukf.kernels.controller import ControllerParams
from uuvgrukf.kernels.current import gauss_markov, make_current, vector_table
from uuvgrukf.kernels.formation import triangle_offsets
from uuvgrukf.kernels.hydro import N_DELTA, HydroParams, mismatched, remus100
from uuvgrukf.kernels.kinematics import body_to_ned
from uuvgrukf.kernels.plan import EpisodePlan, PlanGrid, plan_grid
from uuvgrukf.kernels.plant import PlantParams
from uuvgrukf.sim.scenarios import drawn_plan, nominal_plan, spiral_plan
from uuvgrukf.streams import Streams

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
    # explicit plans of any kind (the spiral columns above are then NaN for non-spirals); None: the spirals
    # the columns describe
    plans: tuple[EpisodePlan, ...] | None = None
    families: tuple[str, ...] | None = None  # the generate family (or scenario kind) of each episode

    @property
    def size(self) -> int:
        return int(self.radius.shape[0])

    def plan_list(self) -> list[EpisodePlan]:
        if self.plans is not None:
            return list(self.plans)
        cols = (self.radius, self.yaw_rate, self.dive_rate, self.x0, self.y0, self.z0, self.psi0)
        return [spiral_plan(r, w, d, (x, y, z, p)) for r, w, d, x, y, z, p in zip(*cols, strict=True)]

    def select(self, idx: slice) -> Episodes:
        """The episodes ``idx`` of this block."""
        return Episodes(**{f: getattr(self, f)[idx] for f in EPISODE_FIELDS},
                        plans=None if self.plans is None else self.plans[idx],
                        families=None if self.families is None else self.families[idx])

    def tile(self, reps: int) -> Episodes:
        """Repeat the whole block ``reps`` times (row ``s * B + b`` is episode ``b``)."""
        return Episodes(**{f: np.tile(getattr(self, f), reps) for f in EPISODE_FIELDS},
                        plans=None if self.plans is None else self.plans * reps,
                        families=None if self.families is None else self.families * reps)

    def as_columns(self) -> dict[str, np.ndarray]:
        cols = {f: getattr(self, f) for f in EPISODE_FIELDS}
        plans = self.plan_list()
        cols["family"] = np.array(self.families or ["paper"] * self.size, dtype=object)
        cols["speed"] = np.array([p.speed for p in plans])
        cols["switches"] = np.array([p.yaw.times.size + p.dive.times.size - 2 for p in plans], dtype=np.int64)
        if any(getattr(p, "fit", None) is not None for p in plans):  # recorded tracks: which file, which window
            cols["track"] = np.array([p.fit.track.path if getattr(p, "fit", None) else "" for p in plans], object)
            cols["track_start_s"] = np.array([p.offset_s if getattr(p, "fit", None) else np.nan for p in plans])
        return cols


def formation_offsets(formation: FormationConfig) -> np.ndarray:
    """Follower offsets [rho_x, rho_y, dz] ``(F, 3)``: explicit, or the paper's triangle (MATH Eq. 31)."""
    if formation.offsets is not None:
        return np.asarray(formation.offsets, float).reshape(-1, 3)
    return triangle_offsets(formation.distance, math.radians(formation.angle_deg))


def with_plans(base: Episodes, plans: list[EpisodePlan], families: list[str]) -> Episodes:
    """``base`` (current, uncertainty phase) flying ``plans``; the spiral columns keep the spirals' values."""
    cols = {f: getattr(base, f).astype(float).copy() for f in EPISODE_FIELDS}
    for i, (p, fam) in enumerate(zip(plans, families, strict=True)):
        cols["x0"][i], cols["y0"][i], cols["z0"][i], cols["psi0"][i] = p.x0, p.y0, p.z0, p.psi0
        spiral = p.yaw.times.size == 1 and p.dive.times.size == 1 and p.yaw.values[0] != 0
        r, w = p.yaw.values[0], p.dive.values[0]
        cols["radius"][i], cols["yaw_rate"][i], cols["dive_rate"][i] = (
            (p.speed / abs(r), r, w) if spiral and fam in ("paper", "spiral") else (np.nan,) * 3)
    return Episodes(**cols, plans=tuple(plans), families=tuple(families))


def drawn_episodes(cfg: Config, episodes: range) -> Episodes:
    """``evaluate.leader=drawn``: episode e flies a plan of ``scenario.kind`` drawn from the scenario's ranges
    with its own stream (``evaluate-leader``, never one that generate uses); current and uncertainty stay the
    scenario's, so only the plan differs between episodes."""
    streams = Streams(cfg.seed)
    kind = cfg.scenario.kind.value
    if kind == "replay":  # windows of the scenario's own track (generate.tracks are generate's, not evaluate's)
        from uuvgrukf.sim.replay import drawn_window

        plans = [drawn_window(cfg.scenario, streams.episode_rng("evaluate-leader", e)) for e in episodes]
    else:
        plans = [drawn_plan(kind, cfg, streams.episode_rng("evaluate-leader", e)) for e in episodes]
    return with_plans(nominal_episodes(cfg, len(episodes)), plans, [kind] * len(plans))


def nominal_episodes(cfg: Config, n: int = 1) -> Episodes:
    """``n`` copies of the configured scenario (by default the paper's spiral, MATH §7) with its nominal plan."""
    s = cfg.scenario
    one = {
        "radius": s.radius, "yaw_rate": s.yaw_rate, "dive_rate": s.dive_rate,
        "x0": s.start[0], "y0": s.start[1], "z0": s.start[2], "psi0": s.start[3],
        "current_speed": cfg.current.mean("speed") if cfg.current.enabled else 0.0,
        "current_direction": math.radians(cfg.current.mean("direction_deg")), "plant_phase": cfg.plant.phase,
    }
    arrays = {k: np.full(n, float(v)) for k, v in one.items()}
    if s.kind is ScenarioKind.spiral:
        return Episodes(**arrays, families=(s.kind.value,) * n)
    plan = nominal_plan(cfg)
    for k in ("radius", "yaw_rate", "dive_rate"):
        arrays[k] = np.full(n, np.nan)
    return Episodes(**arrays, plans=(plan,) * n, families=(s.kind.value,) * n)


@dataclass(frozen=True)
class SimParams:
    dt: float
    n_steps: int
    plan: PlanGrid  # one row per distinct episode, on the control grid
    plan_rows: np.ndarray  # (B,) row of ``plan`` that batch row b flies
    speed: np.ndarray  # (B,) the plan's U per batch row
    plant: PlantParams
    controller: ControllerParams
    offsets: np.ndarray  # (F, 3) follower offsets [rho_x, rho_y, dz]
    compensate_current: bool

    @property
    def n_vehicles(self) -> int:
        return 1 + self.offsets.shape[0]

    @property
    def batch(self) -> int:
        return int(self.plan_rows.shape[0])


def mismatch_draw(cfg: Config, episode_ids: Sequence[int], n_vehicles: int) -> np.ndarray:
    """The factors delta ``(E, N, N_DELTA)`` of ``plant=hydro``, U(-mismatch, mismatch): episode e's from its own
    stream (``plant-mismatch``, episode e), so chunks draw what one batch would and the loss masks, the initial
    conditions and the estimators never change them; vehicle i is row i whatever N (the leader is row 0)."""
    m = cfg.plant.mismatch
    streams = Streams(cfg.seed)
    draws = [streams.episode_rng("plant-mismatch", e).uniform(-1.0, 1.0, size=(n_vehicles, N_DELTA))
             for e in episode_ids]
    return m * np.asarray(draws).reshape(len(episode_ids), n_vehicles, N_DELTA)


def hydro_params(cfg: Config, delta: np.ndarray, current) -> HydroParams:
    """``plant=hydro``: the REMUS-100-class nominal model (the law's), the true model per row (``delta (B, N,
    N_DELTA)``), the actuator limits and the current."""
    pl = cfg.plant
    nominal = remus100(munk=pl.munk)
    return HydroParams(
        nominal=nominal, true=mismatched(nominal, delta),
        tau_max=None if pl.tau_max is None else np.asarray(pl.tau_max, float),
        tau_rate_max=None if pl.tau_rate_max is None else np.asarray(pl.tau_rate_max, float),
        current=current, hold_tau=pl.hold is ThrustHold.tau,
    )


CURRENT_STREAM = 0x63757272  # the spawn key of the current's per-episode streams ("curr"), beside Streams' own


def current_rng(seed: int, episode: int) -> np.random.Generator:
    """Episode e's stream of Gauss-Markov draws: a child of the root seed with its own spawn key, so it depends on
    the seed and the episode number only (a chunk draws what one batch would) and no other stream changes it
    (:class:`uuvgrukf.streams.Streams` spawns children 0 .. len(NAMES) - 1 of the same root)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(CURRENT_STREAM,
                                                                                           int(episode)))))


def current_processes(cfg: Config, episodes: Episodes, episode_ids: Sequence[int]) -> np.ndarray:
    """The Gauss-Markov current of each episode on the control grid and one step beyond, ``(E, T + 1, 3)``:
    speed [m/s], direction and vertical angle [rad] (:func:`uuvgrukf.kernels.current.gauss_markov`), episode e's
    from :func:`current_rng` (3 (T + 1) normals, whatever is constant). Each episode's speed and direction
    processes have the episode's own means (``current_speed``, ``current_direction``: generate's draws, else the
    configured means); the direction's bounds move with its mean, the speed's stay where they are configured.
    A constant component is the episode's value at every step."""
    cur, s = cfg.current, cfg.scenario
    E, T = episodes.size, s.n_steps
    xi = np.stack([current_rng(cfg.seed, e).standard_normal((T + 1, 3)) for e in episode_ids])
    means = np.stack([episodes.current_speed, np.degrees(episodes.current_direction),
                      np.full(E, cur.mean("vertical_deg"))], -1)  # (E, 3) in the configured units
    sigma, mu, low, high = np.zeros(3), np.zeros(3), means.copy(), means.copy()
    for j, c in enumerate(CURRENT_COMPONENTS):
        v = getattr(cur, c)
        if isinstance(v, GaussMarkovConfig):
            shift = means[:, j] - v.mean if c == "direction_deg" else 0.0
            sigma[j], mu[j], low[:, j], high[:, j] = v.sigma, v.mu, v.min + shift, v.max + shift
    x = gauss_markov(xi, means, sigma, mu, low, high, s.dt)
    x[..., 1:] = np.radians(x[..., 1:])
    return x


def build_current(cfg: Config, episodes: Episodes, episode_ids: Sequence[int], n_episodes: int, repeat: int):
    """The current of every batch row (row ``s * E + e`` is episode e): the paper's (MATH Eq. 3), or a
    Gauss-Markov one tabulated per episode (:func:`current_processes`); with ``current.profile`` if set."""
    cur = cfg.current
    tiled = episodes.tile(repeat) if repeat != 1 else episodes
    profile = None if cur.profile is None else np.asarray(cur.profile, float).T  # (2, P)
    extra = {}
    if cur.model == "gauss_markov":
        comps = current_processes(cfg, episodes, episode_ids)
        extra = {"table": vector_table(comps, cfg.scenario.dt, cur.variation, cur.variation_frequency),
                 "rows": np.tile(np.arange(n_episodes), repeat), "dt": cfg.scenario.dt, "components": comps}
    return make_current(
        speed=tiled.current_speed, direction=tiled.current_direction,
        vertical=np.full(tiled.size, math.radians(cur.mean("vertical_deg"))),
        variation=cur.variation, frequency=cur.variation_frequency,
        gains=1.0 / np.asarray(cur.time_constants_s, dtype=float), profile=profile, **extra,
    )


def build_params(cfg: Config, episodes: Episodes, with_followers: bool = True, repeat: int = 1,
                 episode_ids: Sequence[int] | None = None) -> SimParams:
    """Everything the rollout needs for ``repeat`` copies of ``episodes`` (row ``s * E + e`` is episode e):
    the plans are computed once per episode, the per-row parameters tiled. ``episode_ids``: the episode numbers
    of ``episodes`` (default 0 .. E-1), which pick each episode's own mismatch draw under ``plant=hydro`` and its
    own Gauss-Markov current."""
    c, cur, pl, s = cfg.controller, cfg.current, cfg.plant, cfg.scenario
    n_episodes = episodes.size
    plans = episodes.plan_list()
    # identical plans (every nominal episode) share one row of the grid: its memory grows with the distinct plans
    keys = [_plan_key(p) for p in plans]
    first = {k: i for i, k in reversed(list(enumerate(keys)))}
    distinct = sorted(set(first.values()))
    index = {i: j for j, i in enumerate(distinct)}
    grid = plan_grid([plans[i] for i in distinct], np.arange(s.n_steps) * s.dt, s.pitch_on_path)
    rows = np.tile(np.array([index[first[k]] for k in keys], dtype=np.int64), repeat)
    speed = np.tile(np.array([p.speed for p in plans]), repeat)
    tiled = episodes.tile(repeat) if repeat != 1 else episodes
    ids = range(n_episodes) if episode_ids is None else episode_ids
    current = build_current(cfg, episodes, ids, n_episodes, repeat) if cur.enabled else None
    offsets = formation_offsets(cfg.formation) if with_followers else np.zeros((0, 3))
    hydro = None
    if pl.kind is PlantKind.hydro:
        delta = np.tile(mismatch_draw(cfg, ids, 1 + offsets.shape[0]), (repeat, 1, 1))
        hydro = hydro_params(cfg, delta, current)
    plant = PlantParams(
        damping=pl.damping, amplitude=pl.amplitude, frequency=pl.frequency,
        sin_weights=np.asarray(pl.sin_weights, float), cos_weights=np.asarray(pl.cos_weights, float),
        phase=tiled.plant_phase, current=None if hydro is not None else current, substeps=pl.substeps,
        hydro=hydro,
    )
    controller = ControllerParams(
        c1=c.c1, k=c.k, h=c.h, beta=c.beta, phi=c.phi, switching=c.switching.value,
        centres=np.asarray(c.centres, float), width=c.width, gamma=c.gamma, sigma=c.sigma, dt=cfg.scenario.dt,
        w0=c.w0, rbf=c.rbf,
    )
    return SimParams(
        dt=s.dt, n_steps=s.n_steps, plan=grid, plan_rows=rows, speed=speed, plant=plant, controller=controller,
        offsets=offsets, compensate_current=c.compensate_current,
    )


def _plan_key(p: EpisodePlan) -> tuple:
    """Everything that defines a plan's grid, hashable."""
    if hasattr(p, "tabulate"):  # a recorded track's window (uuvgrukf.sim.replay.TrackPlan)
        return p.key()
    sched = tuple(tuple(np.asarray(a, float).tolist())
                  for sc in (p.yaw, p.dive) for a in (sc.times, sc.values, sc.ramps))
    return (float(p.speed), float(p.x0), float(p.y0), float(p.z0), float(p.psi0), *sched)


REFERENCE_DISTANCE = 10.0  # [m] the paper's spacing, for which scenario.followers_init is written (MATH §7)


def slot_shift(formation) -> np.ndarray:
    """How far each follower's slot moves, in the leader's heading frame, from the paper's 10-m triangle to the
    configured one, ``(F, 3)``: zero (exactly) at ``formation.distance=10``, and for explicit
    ``formation.offsets`` (then ``scenario.followers_init`` is taken as written)."""
    F = formation.n_followers
    if formation.offsets is not None:
        return np.zeros((F, 3))
    angle = math.radians(formation.angle_deg)
    return triangle_offsets(formation.distance, angle) - triangle_offsets(REFERENCE_DISTANCE, angle)


def initial_state(cfg: Config, params: SimParams) -> tuple[np.ndarray, np.ndarray]:
    """(eta, eta_dot) at t = 0, ``(B, N, 5)``: the leader at the plan start with theta = 0 and surge U
    (MATH §7: "yaw, surge u, remaining states 0"; a kinematic replay's leader, which is its plan, at the plan's
    state); the followers where ``scenario.followers_init`` puts them
    relative to ``scenario.start``, carried into each plan's own start frame (so every kind starts with the
    paper's formation errors; for a plan that starts at ``scenario.start`` they are the given states).

    ``scenario.followers_init`` is written for the paper's 10-m triangle: at another ``formation.distance`` each
    follower starts displaced with its slot (:func:`slot_shift`), so it keeps the paper's initial *error* relative
    to its own slot instead of starting 10 m from the leader and racing out to a distant slot."""
    B, N = params.batch, params.n_vehicles
    eta0 = np.zeros((B, N, 5))
    nu0 = np.zeros((B, N, 5))
    eta_plan = params.plan.eta[params.plan_rows, 0]
    eta0[:, 0, :3] = eta_plan[:, :3]
    eta0[:, 0, 4] = eta_plan[:, 4]
    nu0[:, 0, 0] = params.speed
    sx, sy, sz, spsi = cfg.scenario.start
    turn = eta_plan[:, 4] - spsi
    c, s = np.cos(turn), np.sin(turn)
    shift = slot_shift(cfg.formation)
    cs, ss = math.cos(spsi), math.sin(spsi)  # the heading frame of scenario.start
    for i, f in enumerate(cfg.scenario.followers_init[: N - 1], start=1):
        sh = shift[i - 1]
        dx = f[0] - sx + (cs * sh[0] - ss * sh[1])
        dy = f[1] - sy + (ss * sh[0] + cs * sh[1])
        eta0[:, i, 0] = eta_plan[:, 0] + c * dx - s * dy
        eta0[:, i, 1] = eta_plan[:, 1] + s * dx + c * dy
        eta0[:, i, 2] = eta_plan[:, 2] + (f[2] - sz + sh[2])
        eta0[:, i, 3] = f[3]
        eta0[:, i, 4] = f[4] + turn
        nu0[:, i, 0] = f[5]
    eta_dot0 = body_to_ned(eta0, nu0)
    if params.plan.kinematic is not None:
        kin = params.plan.kinematic[params.plan_rows]
        eta0[kin, 0] = params.plan.eta[params.plan_rows[kin], 0]
        eta_dot0[kin, 0] = params.plan.eta_dot[params.plan_rows[kin], 0]
    return eta0, eta_dot0

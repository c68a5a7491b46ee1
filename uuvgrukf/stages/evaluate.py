"""``uuvgrukf evaluate``: the formation under packet loss, Monte Carlo over loss realisations (DESIGN §8).

Every requested estimator runs on the same episodes and the same loss masks (paired comparison), stacked into
one batch so that one rollout serves all: row ``s * E + e`` is estimator ``s`` on episode ``e``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from uuvgrukf import __version__
from uuvgrukf.analysis import estimate, stream
from uuvgrukf.analysis import metrics as M
from uuvgrukf.analysis.stats import (
    by_follower,
    comparison_summary,
    episode_stats,
    estimate_by_age,
    paired_summary,
    summarise,
)
from uuvgrukf.config import GRU_ESTIMATORS, ChannelKind, Config, LeaderMode, ScenarioKind, SimBackend, to_dict
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.registry import build_estimator
from uuvgrukf.kernels import channel
from uuvgrukf.predictor.card import card_path
from uuvgrukf.progress import progress
from uuvgrukf.runtime import RunInfo, available_memory_bytes, peak_rss_mb
from uuvgrukf.schema import OUTPUTS, RUN_KIND, RUN_SCHEMA_VERSION, TAU_COLUMNS, TIMESERIES_COLUMNS
from uuvgrukf.sim.params import build_params, drawn_episodes, formation_offsets, initial_state, nominal_episodes
from uuvgrukf.sim.rollout import Record, RolloutInputs, record_bytes, rollout
from uuvgrukf.stages.coverage import current_summary, plan_ranges, replay_record, training_coverage
from uuvgrukf.stages.packets import build_link, build_medium, draw_link, draw_medium, link_summary, packet_columns
from uuvgrukf.state import STATE, expand_groups
from uuvgrukf.streams import Streams

log = logging.getLogger("uuvgrukf")



def draw_channel(cfg: Config, n_episodes: int, n_followers: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Broadcast schedule ``(T,)``, received ``(E, T, F)`` and positioning noise ``(E, M, 1, 10)`` or None,
    from their own streams: the loss rate never changes the initial conditions or the noise."""
    s, ch = cfg.scenario, cfg.channel
    try:
        broadcast = channel.broadcast_steps(s.n_steps, s.dt, ch.broadcast_period_s)
        shape = (n_episodes, int(broadcast.sum()), n_followers)
        rng = Streams(cfg.seed).rng("channel")
        if ch.kind is ChannelKind.bernoulli:
            lost = channel.bernoulli_lost(rng, shape, ch.loss_rate)
        elif ch.kind is ChannelKind.gilbert_elliott or (ch.kind is ChannelKind.acoustic and ch.loss_rate > 0):
            # acoustic: the burst layer on top of the physics (uuvgrukf.sim.link)
            lost = channel.gilbert_elliott_lost(rng, shape, ch.loss_rate, ch.mean_burst)
        else:
            lost = np.zeros(shape, dtype=bool)
    except ValueError as exc:
        raise UserError(f"channel: {exc}") from None
    received = channel.received_mask(broadcast, lost)
    noise = None
    if ch.noise is not None:
        sigma = expand_groups(ch.noise)
        noise = Streams(cfg.seed).rng("noise").normal(size=(n_episodes, shape[1], 1, 10)) * sigma
    return broadcast, received, noise


METRICS_ROW_BYTES = 8 + 8 * (len(M.METRICS) + len(M.FOLLOWER_METRICS) + len(estimate.ESTIMATE_METRICS)
                             + len(estimate.AGE_METRICS))


def memory_needed(cfg: Config) -> int:
    """Bytes evaluate allocates at its peak:

    - what every episode holds for the whole run: its loss masks (drawn once for all ``evaluate.episodes``: the
      uniforms, the lost packets and the ``(E, T, F)`` received mask) and positioning noise (the normal draws and
      the scaled copy), and its metrics-table rows (episode x estimator x follower x quantity), held three times at
      their peak (the chunks' tables, their concatenation, the sorted copy);
    - the inputs of the largest chunk (its masks and noise tiled per estimator, its plan grid and a Gauss-Markov
      current's processes and table);
    - the record of the saved episodes only (every other row's metrics stream, DESIGN §9 / issue 13) and one block
      of the saved time series (every time-series column plus the imm's mode probabilities, 8 bytes each, held as a
      table and once more while Parquet encodes it; the blocks are written one at a time)."""
    ev, s, ch = cfg.evaluate, cfg.scenario, cfg.channel
    S, T, E = len(ev.estimators), s.n_steps, ev.episodes
    N = cfg.formation.n_followers + 1
    F = N - 1
    chunk = min(ev.chunk_episodes or E, E)
    rows = S * chunk
    packets = T // max(1, round(ch.broadcast_period_s / s.dt)) + 1
    noise = packets * 10 * 8 if ch.noise is not None else 0
    per_episode = packets * F * (8 + 1) + T * F + 2 * noise + 3 * S * F * 10 * METRICS_ROW_BYTES
    inputs = rows * T * F + rows * noise + chunk * T * (17 + 2 * 3) * 8
    columns = len(TIMESERIES_COLUMNS) + len(cfg.kalman.imm_models)
    block = N * T * columns * 8 * 2  # one (estimator, episode) block of the time series, as a table and encoded
    saved_rows = S * min(ev.save_timeseries, E)  # kept over every chunk until they are written
    return E * per_episode + record_bytes(saved_rows, T, N) + inputs + (block if saved_rows else 0)


def check_memory(cfg: Config, available: int | None) -> None:
    """Refuse, before allocating, a run that cannot fit in the available memory."""
    need = memory_needed(cfg)
    if available is None or need <= available:
        return
    ev = cfg.evaluate
    gib = 2.0**30
    raise UserError(
        f"evaluate needs about {need / gib:.3g} GiB ({len(ev.estimators)} estimators x "
        f"{ev.chunk_episodes or ev.episodes} episodes per rollout x {cfg.scenario.n_steps} steps) but "
        f"{available / gib:.3g} GiB is available: lower evaluate.chunk_episodes (episodes per rollout, now "
        f"{ev.chunk_episodes}), evaluate.save_timeseries (episodes whose time series is saved, now "
        f"{ev.save_timeseries}) or evaluate.episodes (every episode's loss masks and metrics rows are held to the "
        f"end, now {ev.episodes}), or shorten scenario.duration_s"
    )


def r_gru_floor(cfg: Config) -> np.ndarray:
    """The floor of R_gru for this run: ``kalman.r_gru_floor`` plus the positioning-noise variance, so that a
    prediction made from noisy packets is never trusted more than a packet (``(10,)``)."""
    floor = expand_groups(cfg.kalman.r_gru_floor)
    if cfg.channel.noise is not None:
        floor = floor + expand_groups(cfg.channel.noise) ** 2
    return floor


def load_predictor_for(cfg: Config):
    """The trained GRU, only when a GRU estimator is requested (torch only for a checkpoint without a sidecar that
    belongs to it: :mod:`uuvgrukf.predictor.checkpoint`)."""
    from uuvgrukf.predictor.checkpoint import load_predictor

    if abs(cfg.predictor.sample_period_s - cfg.channel.broadcast_period_s) > 1e-9:
        raise UserError(
            f"predictor.sample_period_s ({cfg.predictor.sample_period_s}) must equal "
            f"channel.broadcast_period_s ({cfg.channel.broadcast_period_s}) for the GRU estimators"
        )
    predictor = load_predictor(cfg.paths.model, cfg.predictor)
    if getattr(predictor, "target", "next") == "residual":
        # R_j never below the packet noise the history was made of (the kinematic Q_j stays as calibrated)
        noise = 0.0 if cfg.channel.noise is None else expand_groups(cfg.channel.noise) ** 2
        R_cal = None if predictor.R_calibrated is None else np.maximum(predictor.R_calibrated, noise)
        return replace(predictor, R=np.maximum(predictor.R, noise), R_calibrated=R_cal)
    # R_gru = the validation residuals floored with THIS run's floor (MATH §7), so the floor can be changed or
    # swept without retraining
    return replace(predictor, r_gru=np.maximum(predictor.r_gru_raw, r_gru_floor(cfg)))


def gru_calibration(cfg: Config, predictor) -> dict:
    """What the run's GRU estimators used: R_gru and its floor (the paper design), or R_j, Q_j and the gains
    per horizon (the residual design)."""
    if predictor is None:
        return {"r_gru": None, "r_gru_floor": None}
    if getattr(predictor, "target", "next") == "residual":
        gain = getattr(predictor, "gain", None)
        return {"r_gru": None, "r_gru_floor": None, "predictor_design": "residual",
                "gain_kind": None if gain is None else gain.value,
                "horizons_s": list(predictor.horizons_s), "R_per_horizon": np.asarray(predictor.R).tolist(),
                "Q_per_horizon": np.asarray(predictor.Q).tolist(), "gains": np.asarray(predictor.gains).tolist()}
    return {"r_gru": [float(v) for v in predictor.r_gru], "r_gru_floor": [float(v) for v in r_gru_floor(cfg)],
            "predictor_design": "next"}


def backend_for(cfg: Config, estimator) -> str:
    """``sim.backend``, or numpy where the compiled loop cannot run the configuration (said once in the log)."""
    if cfg.sim.backend is SimBackend.numpy:
        return "numpy"
    from uuvgrukf.sim.fast import supports

    why = supports(estimator)
    if why is not None:
        log.info("evaluate: the numpy loop runs this configuration: %s", why)
        return "numpy"
    return "numba"


def simulate(
    cfg: Config, show_progress: bool = True, predictor=None, episodes: range | None = None,
    save_episodes: int | None = None,
) -> tuple[Record, list[str], int]:
    """One batched rollout of every estimator on ``episodes`` (default: all): (record, estimator names, count).

    The metrics stream in the loop (``rec.metrics``, with ``realised_loss_rate`` from the masks); the per-step
    record is kept for the first ``save_episodes`` episodes of every estimator (None: all). The loss masks and
    noise are drawn for all ``evaluate.episodes`` and then sliced, so a chunk of episodes sees exactly what it
    would see in one big batch.
    """
    names, E = list(cfg.evaluate.estimators), cfg.evaluate.episodes
    episodes = range(E) if episodes is None else episodes
    if predictor is None and any(n in GRU_ESTIMATORS for n in names):
        predictor = load_predictor_for(cfg)
    S, n = len(names), len(episodes)
    leaders = drawn_episodes(cfg, episodes) if cfg.evaluate.leader is LeaderMode.drawn else nominal_episodes(cfg, n)
    params = build_params(cfg, leaders, repeat=S, episode_ids=episodes)
    eta0, eta_dot0 = initial_state(cfg, params)
    F = params.n_vehicles - 1
    broadcast, received, noise = draw_channel(cfg, E, F)
    sl = slice(episodes.start, episodes.stop)
    drawn = draw_link(cfg, E, F)
    link_ = build_link(cfg, drawn, sl, S)
    inputs = RolloutInputs(
        broadcast=broadcast,
        received=np.tile(received[sl], (S, 1, 1)),
        noise=None if noise is None else np.tile(noise[sl], (S, 1, 1, 1)),
        link=link_, delay_s=float(cfg.channel.delay_s), compensate=bool(cfg.kalman.delay_compensation),
        medium=build_medium(cfg, draw_medium(cfg, E, F + 1), link_, sl, S),
    )
    estimator = build_estimator(cfg, names, n, predictor)
    row_names = [f"episode {episodes[b % n]} (estimator {names[b // n]})" for b in range(S * n)]
    save_rows = None
    if save_episodes is not None:
        keep = max(0, min(save_episodes, n))
        save_rows = np.array([s * n + e for s in range(S) for e in range(keep)], dtype=np.int64)
    backend = backend_for(cfg, estimator)
    log.info("evaluate: episodes %d-%d of %d x %d estimators (%s), %d steps, %s loop", episodes.start,
             episodes.stop - 1, E, S, ", ".join(names), params.n_steps, backend)
    with progress("evaluate", params.n_steps, enabled=show_progress) as update:
        rec = rollout(params, estimator, eta0, eta_dot0, inputs, progress=update, row_names=row_names,
                      backend=backend, save_rows=save_rows, stream=stream.stream_spec(cfg, params, names, n))
    if rec.link is None:
        rec.metrics["realised_loss_rate"] = channel.realised_loss_rate(inputs.broadcast, inputs.received)
    else:  # the loop's decisions, (B, P, F): one "step" per broadcast
        rx = rec.link["received"]
        rec.metrics["realised_loss_rate"] = channel.realised_loss_rate(np.ones(rx.shape[1], bool), rx)
    return rec, names, n


def slot_swing(cfg: Config) -> str | None:
    """A warning when the formation's slots swing faster than the leader moves: the offsets are fixed in the
    leader's heading frame, so a turn at yaw rate r moves a slot at distance L from the leader at about r L.
    None when r L stays below the leader's speed (every turning kind at the paper's spacing)."""
    s = cfg.scenario
    if s.kind is ScenarioKind.spiral:
        r, U = abs(s.yaw_rate), abs(s.yaw_rate) * s.radius
    elif s.kind is ScenarioKind.yoyo and not s.yoyo.legs:
        return None  # constant heading: the slots never swing
    elif s.kind.value == "replay":  # the track's own fastest turn and slowest speed, not scenario.speed
        ranges = plan_ranges(cfg)
        r, U = max(abs(v) for v in ranges["yaw_rate"]), ranges["speed"][0]
    else:
        r, U = s.yaw_rate_max, s.speed
    L = float(np.linalg.norm(formation_offsets(cfg.formation)[:, :2], axis=-1).max())
    if r * L <= U:
        return None
    return (f"formation.distance: a turn at {r:g} rad/s swings slots {L:g} m from the leader at about {r * L:.3g} "
            f"m/s, faster than the leader's {U:.3g} m/s: offsets fixed in the leader's heading frame are not "
            f"physical at this spacing with a turning leader (scenario=yoyo with scenario.yoyo.legs=false keeps "
            f"the heading)")


def surface_breaks(table: pd.DataFrame, leader_depth: np.ndarray) -> list[dict]:
    """Every vehicle that broke the surface (a depth z < 0, z down) in some episode: its name, the episodes (and,
    for a follower, the estimators) in which it did, and the shallowest depth it reached."""
    out = []
    if (leader_depth < 0).any():
        out.append({"vehicle": "leader", "episodes": int((leader_depth < 0).sum()), "estimators": [],
                    "min_depth_m": float(leader_depth.min())})
    rows = table[(table.quantity == "x") & (table.min_depth_m < 0)]
    for v, g in rows.groupby("vehicle", sort=True):
        out.append({"vehicle": f"UUV{int(v) + 1}", "episodes": int(g.episode.nunique()),
                    "estimators": sorted(map(str, g.estimator.unique())), "min_depth_m": float(g.min_depth_m.min())})
    return out


def metrics_table(cfg: Config, rec: Record, names: list[str], E: int, first: int = 0) -> pd.DataFrame:
    """One row per episode x estimator x follower x quantity (DESIGN §9); episodes numbered from ``first``.

    The values are the streaming metrics of the rollout (``rec.metrics``, :mod:`uuvgrukf.analysis.stream`); the
    per-follower metrics (separation, loss rate, the leader-estimate and phase metrics of
    :mod:`uuvgrukf.analysis.estimate`) repeat over the follower's ten quantity rows."""
    m = rec.metrics if rec.metrics is not None else stream.record_metrics(cfg, rec, names, E)
    values = {k: m[k] for k in M.METRICS}
    sep = m["min_separation_m"][:, 1:]  # (B, F)
    B, F = sep.shape
    b_idx, f_idx, q_idx = np.meshgrid(np.arange(B), np.arange(F), np.arange(10), indexing="ij")
    cols = {
        "episode": (first + b_idx % E).ravel().astype(np.int32),
        "estimator": pd.Categorical(np.asarray(names)[(b_idx // E).ravel()], categories=names),
        "vehicle": (f_idx + 1).ravel().astype(np.int16),
        "quantity": pd.Categorical(np.asarray(M.QUANTITIES)[q_idx.ravel()], categories=list(M.QUANTITIES)),
    }
    cols |= {k: v.ravel() for k, v in values.items()}
    cols["min_separation_m"] = np.repeat(sep.ravel(), 10)
    cols["min_depth_m"] = np.repeat(m["min_depth_m"][:, 1:].ravel(), 10)
    cols["realised_loss_rate"] = np.repeat(m["realised_loss_rate"].ravel(), 10)
    cols["saturated_fraction"] = np.repeat(m["saturated_fraction"][:, 1:].ravel(), 10)
    per_follower = {k: m[k] for k in estimate.ESTIMATE_METRICS + estimate.AGE_METRICS}
    cols |= {k: np.repeat(v.ravel(), 10) for k, v in per_follower.items()}  # per follower, as the separation
    return pd.DataFrame(cols)


TIMESERIES_KEYS = ("episode", "estimator", "vehicle", "t")  # the columns of a time series with no rows


def timeseries_table(rec: Record, names: list[str], E: int, n_save: int, first: int = 0,
                     batch_rows: np.ndarray | None = None) -> pd.DataFrame:
    """Long format, one row per (episode, estimator, vehicle, step) for the first ``n_save`` episodes of the
    record (numbered from ``first``), or for the batch rows ``batch_rows`` (row ``s * E + e``)."""
    n_save = min(n_save, E)
    if batch_rows is None:
        batch_rows = np.array([s * E + e for s in range(len(names)) for e in range(n_save)], dtype=int)
    if batch_rows.size == 0:
        return pd.DataFrame({c: [] for c in TIMESERIES_KEYS})
    return pd.DataFrame(timeseries_columns(rec, names, E, first, batch_rows))


def timeseries_columns(rec: Record, names: list[str], E: int, first: int, batch_rows: np.ndarray) -> dict:
    """:func:`timeseries_table`'s columns for the batch rows ``batch_rows`` (at least one), as arrays."""
    # positions of those rows in the record (which holds the saved rows only, in ``rec.rows`` order)
    rows = batch_rows if rec.rows is None else np.searchsorted(rec.rows, batch_rows)
    if rec.rows is not None and not np.array_equal(rec.rows[rows], batch_rows):
        raise ValueError("the record does not hold the episodes whose time series is asked for")
    _, T, N, _ = rec.eta.shape
    state = np.concatenate([rec.eta[rows], rec.eta_dot[rows]], -1)  # (R, T, N, 10)
    desired = np.concatenate([rec.eta_d[rows], rec.eta_dot_d[rows]], -1)
    err = M.errors(rec.eta[rows], rec.eta_dot[rows], rec.eta_d[rows], rec.eta_dot_d[rows])
    hat = np.concatenate([state[:, :, :1], rec.hat[rows]], 2)  # the leader's "estimate" is its own state
    received = np.concatenate([np.broadcast_to(rec.broadcast[None, :, None], (rows.size, T, 1)),
                               rec.received[rows]], 2)
    order = (0, 2, 1)  # (R, T, N) -> (R, N, T): rows grouped by episode, estimator, vehicle, then time
    R = rows.size
    cols = {
        "episode": np.repeat((first + batch_rows % E).astype(np.int32), N * T),
        "estimator": pd.Categorical.from_codes(np.repeat(batch_rows // E, N * T), categories=names),
        "vehicle": np.tile(np.repeat(np.arange(N, dtype=np.int16), T), R),
        "t": np.tile(rec.t, R * N),
    }
    for j, q in enumerate(STATE):
        cols[q] = state[..., j].transpose(order).ravel()
    for prefix, arr in (("d_", desired), ("e_", err), ("hat_", hat)):
        for j, q in enumerate(STATE):
            cols[prefix + q] = arr[..., j].transpose(order).ravel()
    cols["yaw_cmd"] = np.repeat(rec.yaw_cmd[rows][:, None, :], N, 1).ravel()
    cols["dive_cmd"] = np.repeat(rec.dive_cmd[rows][:, None, :], N, 1).ravel()
    cols["broadcast"] = np.tile(rec.broadcast, R * N)
    cols["received"] = received.transpose(order).ravel()
    cols |= plant_columns(rec, rows)
    cols |= current_columns(rec, rows)
    cols |= packet_columns(rec, batch_rows)
    for name, v in rec.extras.items():  # per-step estimator outputs (imm_p_<mode>): NaN for the leader, other rows
        cols[name] = np.concatenate([np.full((R, T, 1), np.nan), v[rows]], 2).transpose(order).ravel()
    return cols


def plant_columns(rec: Record, rows: np.ndarray) -> dict[str, np.ndarray]:
    """The time-series columns of the plant for record ``rows``: the applied tau per DOF (``tau_surge`` ...
    ``tau_yaw`` [N, N m], NaN under plant=fl) and ``saturated``, in :func:`timeseries_table`'s row order."""
    order = (0, 2, 1)
    cols = {name: rec.tau[rows][..., j].transpose(order).ravel() for j, name in enumerate(TAU_COLUMNS)}
    cols["saturated"] = rec.saturated[rows].transpose(order).ravel()
    return cols


def current_columns(rec: Record, rows: np.ndarray) -> dict[str, np.ndarray]:
    """``current_n``, ``current_e``, ``current_d``: the current V_c^n each vehicle felt at its own depth [m/s] (zero
    without a current), in :func:`timeseries_table`'s row order."""
    c = rec.current[rows] if rec.current is not None else np.zeros((*rec.eta[rows].shape[:3], 3))
    return {f"current_{a}": c[..., j].transpose(0, 2, 1).ravel() for j, a in enumerate("ned")}


def run_evaluate(cfg: Config, out_dir: str | os.PathLike, info: RunInfo | None = None) -> dict:
    """Simulate and write the four outputs of DESIGN §8 into ``out_dir`` (each written atomically).

    ``evaluate.chunk_episodes`` bounds memory: episodes run in chunks of that size (all estimators of a chunk in
    one rollout); the results equal one big batch (batch invariance, same masks; the GRU predicts in float64,
    so how many histories one call holds changes nothing beyond ~1e-15). A run that cannot fit in the available
    memory is refused before anything is allocated.
    """
    start = time.perf_counter()
    info = info or RunInfo()
    ev = cfg.evaluate
    check_memory(cfg, available_memory_bytes())
    if (swing := slot_swing(cfg)) is not None:
        log.warning("evaluate: %s", swing)
    predictor = load_predictor_for(cfg) if any(n in GRU_ESTIMATORS for n in ev.estimators) else None
    current = current_summary(cfg)  # the current the leader's plans fly through (and the GRU's, if any)
    ood = training_coverage(cfg, predictor, current)
    chunk = ev.chunk_episodes or ev.episodes
    tables, saved, leader_saturated, leader_depth, links = [], [], [], [], []
    rollout_s = compile_s = 0.0
    backend = None
    for first in range(0, ev.episodes, chunk):
        episodes = range(first, min(first + chunk, ev.episodes))
        t_roll = time.perf_counter()
        rec, names, n = simulate(cfg, show_progress=ev.progress, predictor=predictor, episodes=episodes,
                                 save_episodes=max(0, ev.save_timeseries - first))
        rollout_s += time.perf_counter() - t_roll - rec.compile_s
        compile_s += rec.compile_s
        backend = rec.backend
        tables.append(metrics_table(cfg, rec, names, n, first))
        leader_saturated.append(rec.metrics["saturated_fraction"][:n, 0])  # the same in every row
        leader_depth.append(rec.metrics["min_depth_m"][:n, 0])
        packets = {**rec.packets, **(rec.link or {})}
        if rec.medium is not None:  # the separation each follower believed at each frame, and the true one
            packets |= {k: rec.medium[k] for k in ("believed_sep_m", "true_sep_m", "heard_age_s")}
        links.append({k: v.reshape(len(names), n, *v.shape[1:]) for k, v in packets.items()})
        if first < ev.save_timeseries:
            saved.append((first, n, rec))  # the record holds the saved rows only
        del rec
    table = pd.concat(tables, ignore_index=True)
    table = table.sort_values(["estimator", "episode", "vehicle", "quantity"], kind="stable", ignore_index=True)
    summary = {
        "schema_version": RUN_SCHEMA_VERSION, "kind": RUN_KIND, "version": __version__, "seed": cfg.seed,
        "episodes": ev.episodes, "estimators": names, "steps": cfg.scenario.n_steps, "dt": cfg.scenario.dt,
        "scenario": {"kind": cfg.scenario.kind.value, "leader": ev.leader.value},
        "replay": replay_record(cfg), "current": current,
        "channel": to_dict(cfg.channel), "transition": cfg.kalman.transition.value,
        "features": cfg.predictor.features.value, "threads": info.threads, "wall_s": None,
        "backend": backend, "timing": {"rollout_s": rollout_s, "compile_s": compile_s, "wall_s": None},
        "peak_rss_mb": None,
        "overrides": list(info.overrides), "sweep": info.sweep,
        **gru_calibration(cfg, predictor),
        "model_card": None if predictor is None else str(card_path(cfg.paths.model)),
        "out_of_distribution": ood,
        "summary": summarise(table, names), "comparison": comparison_summary(table, names),
        "paired": paired_summary(table, names), "followers": by_follower(table, names),
        "estimate_by_age": estimate_by_age(table, names),
        "leader": {"saturated_fraction": episode_stats(np.concatenate(leader_saturated)).to_dict(),
                   "min_depth_m": episode_stats(np.concatenate(leader_depth), signed=True).to_dict()},
        "surface_breaks": surface_breaks(table, np.concatenate(leader_depth)),
        "link": link_summary(links, names, table, cfg.scenario.n_steps),
    }
    for b in summary["surface_breaks"]:
        log.warning("evaluate: %s broke the surface in %d of %d episodes (%s; shallowest %.2f m)", b["vehicle"],
                    b["episodes"], ev.episodes, ", ".join(b["estimators"]) or "every estimator", b["min_depth_m"])
    summary["wall_s"] = summary["timing"]["wall_s"] = time.perf_counter() - start
    out = Path(out_dir)
    _write_outputs(out, {
        "timeseries.parquet": lambda p: write_timeseries(p, saved, names, ev.save_timeseries),
        "metrics.parquet": lambda p: table.to_parquet(p, index=False),
        "config.yaml": lambda p: p.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False)),
        "summary.json": lambda p: p.write_text(_json(_with_peak(summary))),
    })
    log.info("evaluate: wrote %s in %.1f s", out, summary["wall_s"])
    return summary


def arrow_table(cols: dict):
    """``pa.Table.from_pandas(pd.DataFrame(cols), preserve_index=False)`` without the DataFrame: the same
    columns, types, nulls (a float NaN is null, as pandas writes it) and pandas metadata (taken from an empty
    frame of the same columns), each array converted once instead of copied into and out of pandas' blocks."""
    import pyarrow as pa

    schema = pa.Schema.from_pandas(pd.DataFrame({k: v[:0] for k, v in cols.items()}), preserve_index=False)
    return pa.Table.from_arrays([pa.array(v, type=schema.field(k).type, from_pandas=True) for k, v in cols.items()],
                                schema=schema)


def write_timeseries(path: Path, saved: list[tuple[int, int, Record]], names: list[str], n_save: int) -> None:
    """``timeseries.parquet`` in the one-batch order (estimator, episode, vehicle, t), one row group per
    (estimator, episode) block, so that only one block's table is in memory at a time. ``saved``: (first episode,
    episodes, record) per chunk.

    Dictionary encoding only for the columns that are not floats: a float column (mostly distinct values) never
    fits a dictionary page, and trying cost three quarters of the write for a file 8 % larger."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    writer = None
    try:
        for s in range(len(names)):
            for first, n, rec in saved:
                for e in range(min(n_save - first, n)):
                    t = arrow_table(timeseries_columns(rec, names, n, first, np.array([s * n + e])))
                    if writer is None:
                        dictionary = [f.name for f in t.schema if not pa.types.is_floating(f.type)]
                        writer = pq.ParquetWriter(path, t.schema, use_dictionary=dictionary)
                    writer.write_table(t)
                    del t
        if writer is None:  # nothing saved: an empty table with the key columns
            pd.DataFrame({c: [] for c in TIMESERIES_KEYS}).to_parquet(path, index=False)
    finally:
        if writer is not None:
            writer.close()


def _with_peak(summary: dict) -> dict:
    """``summary`` with the peak resident memory so far (measured after the other outputs are written)."""
    summary["peak_rss_mb"] = peak_rss_mb()
    return summary


def _json(obj: object) -> str:
    """summary.json's text: strict JSON, a NaN statistic (a phase without steps) written as null."""
    from uuvgrukf.io import json_text

    return json_text(obj) + "\n"


def _write_outputs(out: Path, writers: dict) -> None:
    """Write every output to a temporary file first, then rename them all (summary.json last)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create run directory {out}: {exc.strerror or exc}") from None
    tmps: dict[str, Path] = {}
    try:
        for name in OUTPUTS:
            tmp = out / f".{name}.partial"
            writers[name](tmp)
            tmps[name] = tmp
        for name in OUTPUTS:
            os.replace(tmps[name], out / name)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    finally:
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                tmp.unlink()

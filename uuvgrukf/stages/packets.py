"""The link around the rollout, for ``evaluate``: what is drawn before it (the acoustic link's per-packet draws,
the shared medium's frame offsets and links) and what the packets give after it (``summary.json``'s ``"link"``,
the time series' packet columns). Shapes: per packet ``(rows, broadcasts, followers)``."""

from __future__ import annotations

import numpy as np
import pandas as pd

from uuvgrukf.config import ChannelKind, Config, MacKind
from uuvgrukf.errors import UserError
from uuvgrukf.kernels import channel
from uuvgrukf.sim import link, medium
from uuvgrukf.sim.params import formation_offsets
from uuvgrukf.sim.rollout import Record
from uuvgrukf.streams import Streams


def draw_medium(cfg: Config, n_episodes: int, n_vehicles: int) -> dict | None:
    """channel.mac=aloha|tdma: the frames' start offsets ``(E, P, N)`` and the followers' links ``(E, P, N, N)``
    (acoustic: the draws of :func:`uuvgrukf.sim.link.draws`; the other kinds: lost by their own loss model), from
    the stream "medium" (always the same number of draws per frame, so tdma and aloha see the same links). None
    for leader_only. A TDMA slot that breaks the rule or the frame is refused."""
    ch = cfg.channel
    if ch.mac is MacKind.leader_only:
        return None
    s = cfg.scenario
    P = int(channel.broadcast_steps(s.n_steps, s.dt, ch.broadcast_period_s).sum())
    N = n_vehicles
    slot = 0.0
    if ch.mac is MacKind.tdma:
        try:
            slot = medium.check_tdma(ch, formation_offsets(cfg.formation), N)
        except ValueError as exc:
            raise UserError(str(exc)) from None
    rng = Streams(cfg.seed).rng("medium")
    u = rng.random((n_episodes, P, N - 1))
    offsets = medium.frame_offsets(ch.mac.value, u, slot,
                                   ch.jitter_s if ch.jitter_s is not None else ch.broadcast_period_s)
    shape = (n_episodes, P, N * N)
    if ch.kind is ChannelKind.acoustic:
        pair_draws = tuple(a.reshape(n_episodes, P, N, N) for a in link.draws(ch, rng, shape))
        pair_lost = None
    else:
        pair_draws = None
        lost = (channel.gilbert_elliott_lost(rng, shape, ch.loss_rate, ch.mean_burst)
                if ch.kind is ChannelKind.gilbert_elliott else channel.bernoulli_lost(rng, shape, ch.loss_rate))
        pair_lost = lost.reshape(n_episodes, P, N, N)
    return {"offsets": offsets, "pair_draws": pair_draws, "pair_lost": pair_lost}


def build_link(cfg: Config, drawn: tuple[np.ndarray, ...] | None, sl: slice, S: int) -> link.Link | None:
    """The :class:`uuvgrukf.sim.link.Link` of the episodes ``sl`` tiled over ``S`` estimators (None: not acoustic)."""
    if drawn is None:
        return None
    return link.Link(link.budget(cfg.channel), *(np.tile(a[sl], (S, 1, 1)) for a in drawn))


def build_medium(cfg: Config, drawn: dict | None, link_: link.Link | None, sl: slice, S: int):
    """The :class:`uuvgrukf.sim.medium.Medium` of the episodes ``sl`` tiled over ``S`` estimators (None: none)."""
    if drawn is None:
        return None
    ch = cfg.channel

    def tile(a):
        return None if a is None else np.tile(a[sl], (S,) + (1,) * (a.ndim - 1))

    return medium.Medium(
        mac=ch.mac.value, airtime_s=float(ch.airtime_s), processing_s=float(ch.processing_s),
        sound_speed_mps=float(ch.sound_speed_mps), period_s=float(ch.broadcast_period_s), relay=bool(ch.relay),
        offsets=tile(drawn["offsets"]), link=link_,
        pair_draws=None if drawn["pair_draws"] is None else tuple(tile(a) for a in drawn["pair_draws"]),
        pair_lost=tile(drawn["pair_lost"]))


def draw_link(cfg: Config, n_episodes: int, n_followers: int) -> tuple[np.ndarray, ...] | None:
    """channel=acoustic: the per-packet draws (u, |h|^2, g) ``(E, P, F)`` of :func:`uuvgrukf.sim.link.draws` from
    their own stream; None for the other kinds."""
    ch = cfg.channel
    if ch.kind is not ChannelKind.acoustic:
        return None
    P = int(channel.broadcast_steps(cfg.scenario.n_steps, cfg.scenario.dt, ch.broadcast_period_s).sum())
    return link.draws(ch, Streams(cfg.seed).rng("link"), (n_episodes, P, n_followers))


# bytes of one metrics-table row: episode, estimator, vehicle, quantity (8 together), then one float64 (or int64)
# per metric


def _nanmean(a: np.ndarray) -> float | None:
    """The mean of the finite values, None when there is none."""
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


def link_summary(links: list[dict], names: list[str], table: pd.DataFrame, T: int) -> dict:
    """Per estimator and follower, over every episode and broadcast: ``loss_rate`` (packets not received),
    ``delay_mean_s`` (stamp to decode, received packets; the fusion uses it rounded up to the control step),
    ``aoi_mean_s`` and ``aoi_peak_s`` (the mean over episodes of the follower's age of information, MATH §12.5),
    ``dropped`` (received packets never fused: arrived after a newer one, MATH §12.3), ``in_flight_at_end``
    (received packets that arrive after the run's last step; a 0.5-s delay leaves none), and for
    channel=acoustic ``snr_mean_db`` and ``range_mean_m`` at transmit time (null for the other kinds). ``links``:
    one dict per chunk of ``(estimators, episodes, broadcasts, followers)`` arrays. With ``channel.mac=aloha|tdma``
    also ``lost_by_cause`` (the leader's own packets to the follower lost to the channel, a collision or the
    follower's own transmission, ``deaf``), ``relay_share`` (of the leader's states it received, the share that
    came by relay) and ``leader_info_loss`` (the leader's broadcasts that reached it neither directly nor by relay:
    ``loss_rate``, which counts after the relay), ``min_separation_believed_m`` (the smallest distance to another
    vehicle the follower believed at a frame, from its newest packet of each, :func:`uuvgrukf.sim.medium.
    believed_separation`) next to ``min_separation_true_m`` (the true one at the same frames); both per episode
    the smallest, then the mean over episodes, and ``neighbour_age_mean_s`` (per other vehicle, the mean age of the
    newest packet the follower holds from it, at the frames)."""
    cat = {k: np.concatenate([c[k] for c in links], axis=1) for k in links[0]}
    F = cat["received"].shape[-1]
    x = table[table.quantity == "x"]
    out = {}
    for s, name in enumerate(names):
        rows = x[x.estimator == name]
        per = {}
        for f in range(F):
            rx = cat["received"][s, :, :, f]
            g = rows[rows.vehicle == f + 1]
            per[f"UUV{f + 2}"] = {
                "loss_rate": float(1.0 - rx.mean()) if rx.size else None,
                "delay_mean_s": float(cat["delay_s"][s, :, :, f][rx].mean()) if rx.any() else None,
                "aoi_mean_s": float(g.aoi_mean_s.mean()), "aoi_peak_s": float(g.aoi_peak_s.mean()),
                "dropped": int((rx & ~cat["fused"][s, :, :, f] & (cat["arrival"][s, :, :, f] < T)).sum()),
                "in_flight_at_end": int((rx & (cat["arrival"][s, :, :, f] >= T)).sum()),
                "snr_mean_db": float(np.mean(cat["snr_db"][s, :, :, f])) if "snr_db" in cat else None,
                "range_mean_m": float(np.mean(cat["range_m"][s, :, :, f])) if "range_m" in cat else None,
            }
            if "cause" in cat:  # channel.mac=aloha|tdma: why the leader's own packets were lost, and the relay
                cause, relayed = cat["cause"][s, :, :, f], cat["relayed"][s, :, :, f]
                per[f"UUV{f + 2}"] |= {
                    "lost_by_cause": {name: int((cause == code).sum())
                                      for code, name in enumerate(medium.CAUSES) if code != medium.OK},
                    "relay_share": float(relayed[rx].mean()) if rx.any() else None,
                    "leader_info_loss": float(1.0 - rx.mean()) if rx.size else None,
                    # per episode the smallest over the frames, then the mean over episodes
                    "min_separation_believed_m": float(np.nanmean(np.fmin.reduce(
                        cat["believed_sep_m"][s, :, :, f], axis=1))),
                    "min_separation_true_m": float(np.mean(cat["true_sep_m"][s, :, :, f].min(1))),
                    # the age of the follower's newest packet from each other vehicle at the frames, mean
                    "neighbour_age_mean_s": {
                        ("leader" if j == 0 else f"UUV{j + 1}"): _nanmean(cat["heard_age_s"][s, :, :, j, f + 1])
                        for j in range(F + 1) if j != f + 1},
                }
        out[name] = per
    return out


def packet_columns(rec: Record, batch_rows: np.ndarray) -> dict[str, np.ndarray]:
    """The time-series columns of the link for the batch rows ``batch_rows``, in :func:`timeseries_table`'s row
    order (NaN, or False, on the leader's rows): ``aoi_s``, the follower's age of information t - t_s of the newest
    packet it fused (MATH §12.5; t = 0 counts as a packet, as in the metrics), and at each broadcast instant the
    packet stamped there: ``packet_delay_s`` (stamp to decode), ``packet_arrival_t`` (the time it was used from;
    NaN: not within the run), ``packet_range_m`` and ``packet_snr_db`` (channel=acoustic; NaN otherwise),
    ``packet_fused``, ``packet_relayed`` (channel.relay), ``packet_lost_cause`` (channel, collision, deaf; empty
    when the leader's state was received, directly or relayed, or no packet) and ``packet_direct_cause`` (the
    leader's own packet: ok, channel, collision or deaf, whatever the relay did)."""
    T = rec.t.size
    R = batch_rows.size
    pk = {k: v[batch_rows] for k, v in rec.packets.items()}  # (R, P, F)
    F = pk["arrival"].shape[-1]
    bsteps = np.flatnonzero(rec.broadcast)
    stamp = np.zeros((R, T, F), dtype=np.int64)
    r, m, f = np.nonzero(pk["fused"])
    np.maximum.at(stamp, (r, pk["arrival"][r, m, f], f), bsteps[m])
    stamp = np.maximum.accumulate(stamp, axis=1)
    at = {"aoi_s": rec.t[None, :, None] - rec.t[stamp]}
    dt = rec.t[1] - rec.t[0] if T > 1 else 0.0
    arrival_t = np.where(pk["arrival"] < T, np.minimum(pk["arrival"], T) * dt, np.nan)
    link = rec.link or {}
    for name, v in (("packet_delay_s", pk["delay_s"]), ("packet_arrival_t", arrival_t),
                    ("packet_range_m", link["range_m"][batch_rows] if "range_m" in link else None),
                    ("packet_snr_db", link["snr_db"][batch_rows] if "snr_db" in link else None)):
        a = np.full((R, T, F), np.nan)
        if v is not None:
            a[:, bsteps] = v
        at[name] = a
    order = (0, 2, 1)
    cols = {name: np.concatenate([np.full((R, T, 1), np.nan), a], 2).transpose(order).ravel() for name, a in at.items()}
    # the packet's fate: why it was lost (sim.medium.CAUSES; without a medium every loss is the channel's), relayed
    cause = pk.get("cause", np.where(pk["received"], medium.OK, medium.CHANNEL)).astype(np.int8)
    flags = {"packet_fused": pk["fused"], "packet_relayed": pk.get("relayed", np.zeros(pk["fused"].shape, bool))}
    for name, v in flags.items():
        a = np.zeros((R, T, F), dtype=bool)
        a[:, bsteps] = v
        cols[name] = np.concatenate([np.zeros((R, T, 1), bool), a], 2).transpose(order).ravel()
    code = np.full((R, T, F + 1), -1, np.int8)  # -1: no packet stamped at that step (and the leader's rows)
    code[:, bsteps, 1:] = np.where(pk["received"], -1, cause)
    names = np.array(["", *medium.CAUSES])  # index code + 1: "" for none, "ok" is never written (received: -1)
    cols["packet_lost_cause"] = pd.Categorical(names[code.transpose(order).ravel() + 1],
                                               categories=["", *medium.CAUSES[1:]])
    code[:, bsteps, 1:] = cause  # the direct packet's own fate, also when a relay delivered the state
    cols["packet_direct_cause"] = pd.Categorical(names[code.transpose(order).ravel() + 1],
                                                 categories=["", *medium.CAUSES])
    return cols

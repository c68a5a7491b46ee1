"""The shared, half-duplex medium (issue 19, MATH §12.4): every vehicle transmits, and what one vehicle sends can
deafen or collide with what another receives.

Under ``channel.mac=aloha`` or ``tdma`` each vehicle sends one packet per frame (the broadcast period T): its own
state and, with ``channel.relay=true``, for a follower, the newest leader packet it holds. Vehicle j starts its
packet s_j after the frame's broadcast instant t_m:

    tdma:   s_j = j * slot (leader first, then the followers in order; ``channel.slot_s`` or, auto, the rule
            slot = T_tx + d_max/c + guard with d_max the widest spacing of the formation's slots)
    aloha:  s_0 = 0 (the leader keeps its schedule: its stamps stay the broadcast instants), s_j ~ U[0, jitter)
            per frame for a follower (``channel.jitter_s``, default the whole period), from the stream "medium"

and vehicle i hears it on [t_m + s_j + d_ij/c, ... + T_tx]. The packet from j to i is lost, with its cause:

    deaf:       i transmits during that interval (half-duplex: a modem cannot decode while it sends);
    collision:  another vehicle's packet (this frame, or the one before or after) overlaps it at i;
    channel:    the link itself loses it: channel=acoustic, the PER of its own budget at d_ij (as the leader's,
                uuvgrukf.sim.link, from draws of the stream "medium" for the followers' links), and the burst layer
                on the leader's links; the other kinds, their own loss model, drawn independently per link.

(in that order when several apply). Every range is taken at the frame's broadcast instant, from the vehicles'
actual positions then: within one frame (4 s) a vehicle moves about 6 m, which shifts an arrival by 4 ms.

The leader's state reaches follower i directly, decoded at s_0 + T_tx + d_0i/c + T_proc, or, with relay, through a
follower g that had decoded it before its own packet started, at s_g + T_tx + d_gi/c + T_proc (the earliest that
succeeds); a relayed copy carries the original stamp, so the delivery layer (:mod:`uuvgrukf.sim.delivery`) fuses it
at that stamp like a direct one. A slot with neither closes when the last relay could have arrived (the direct
decode time without relay). A relay of an older leader packet than the frame's (g missed the frame's) is left out:
the follower has closed that slot already.

Shapes: offsets ``(B, P, N)`` (rows, frames, vehicles); pair arrays ``(B, N, N)`` indexed [sender, receiver].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uuvgrukf.kernels import acoustic
from uuvgrukf.sim.link import Link, LinkBudget

OK, CHANNEL, COLLISION, DEAF = 0, 1, 2, 3
CAUSES = ("ok", "channel", "collision", "deaf")  # the lost_cause codes


def slot_rule_s(airtime_s: float, d_max_m: float, sound_speed_mps: float, guard_s: float) -> float:
    """The shortest TDMA slot that no packet outlasts: T_tx + d_max/c + guard (MATH §12.4)."""
    return airtime_s + d_max_m / sound_speed_mps + guard_s


def max_spacing_m(offsets: np.ndarray) -> float:
    """The widest distance between two slots of the formation (the leader at the origin), ``offsets (F, 3)``."""
    pts = np.concatenate([np.zeros((1, 3)), np.asarray(offsets, float)], 0)
    return float(np.linalg.norm(pts[:, None] - pts[None, :], axis=-1).max())


@dataclass(frozen=True)
class Medium:
    """The MAC, its per-frame draws and the channel of every link, for every batch row."""

    mac: str  # "aloha" | "tdma"
    airtime_s: float
    processing_s: float
    sound_speed_mps: float
    period_s: float
    relay: bool
    offsets: np.ndarray  # (B, P, N) start of each vehicle's packet after the broadcast instant [s]
    link: Link | None  # channel=acoustic: the leader's links (the draws of uuvgrukf.sim.link) and the budget
    pair_draws: tuple[np.ndarray, np.ndarray, np.ndarray] | None  # acoustic: (u, |h|^2, g) (B, P, N, N)
    pair_lost: np.ndarray | None  # the other kinds: (B, P, N, N) the followers' links lost by the loss model

    def rows(self, idx) -> Medium:
        def sel(a):
            return None if a is None else a[idx]

        return Medium(self.mac, self.airtime_s, self.processing_s, self.sound_speed_mps, self.period_s, self.relay,
                      self.offsets[idx], None if self.link is None else self.link.rows(idx),
                      None if self.pair_draws is None else tuple(a[idx] for a in self.pair_draws),
                      sel(self.pair_lost))

    def _channel_ok(self, m: int, pos: np.ndarray, leader_rx: np.ndarray, d: np.ndarray):
        """(j -> i kept by the link alone ``(B, N, N)``, the leader links' range and SNR ``(B, F)`` or None)."""
        B, N, _ = pos.shape
        ok = np.ones((B, N, N), dtype=bool)
        snr = None
        if self.link is not None:
            rx, _, snr, _ = self.link.decide(m, pos[:, 0], pos[:, 1:])
            ok[:, 0, 1:] = rx & leader_rx  # the physics and the burst layer
            p: LinkBudget = self.link.budget
            mean = acoustic.snr_db(p.source_level_db, d, p.frequency_khz, p.spreading, p.shipping, p.wind_mps,
                                   p.bandwidth_hz)
            u, power, gain = (a[:, m] for a in self.pair_draws)
            faded = acoustic.faded_snr_db(mean, power, gain)
            per = acoustic.per_from_snr(faded, p.bandwidth_hz, p.bitrate_bps, p.n_bytes, p.modulation, p.min_per,
                                        p.detect_snr_db)
            ok[:, 1:] = (u >= per)[:, 1:]
        else:
            ok[:, 0, 1:] = leader_rx
            ok[:, 1:] = ~self.pair_lost[:, m, 1:]
        return ok, snr

    def decide(self, m: int, pos: np.ndarray, leader_rx: np.ndarray) -> dict[str, np.ndarray]:
        """Frame m from the vehicles' positions ``(B, N, 3)`` at its broadcast instant; ``leader_rx (B, F)``: the
        leader's links kept by the loss mask (the burst layer on channel=acoustic). Returns, for the leader's state
        at each follower ``(B, F)``: "received", "delay_s" (stamp to decode, or to the slot's close when lost),
        "cause" (of the direct packet), "relayed", "range_m", "snr_db" (acoustic, else NaN); and per link
        ``(B, N, N)`` [sender, receiver] "pair_cause"."""
        B, N, _ = pos.shape
        F = N - 1
        c, tau = self.sound_speed_mps, self.airtime_s
        diff = pos[:, :, None, :] - pos[:, None, :, :]
        d = np.sqrt((diff * diff).sum(-1))  # (B, N, N) symmetric
        ok, snr = self._channel_ok(m, pos, leader_rx, d)
        # the packets on the water: this frame's and its neighbours' (an offset near T reaches into the next frame)
        P = self.offsets.shape[1]
        starts = [self.offsets[:, m]]
        if m > 0:
            starts.append(self.offsets[:, m - 1] - self.period_s)
        if m + 1 < P:
            starts.append(self.offsets[:, m + 1] + self.period_s)
        s0 = starts[0]
        arrive = s0[:, :, None] + d / c  # (B, N, N): start of j's packet at i
        deaf = np.zeros((B, N, N), dtype=bool)
        collided = np.zeros((B, N, N), dtype=bool)
        eye = np.eye(N, dtype=bool)
        for s in starts:
            deaf |= np.abs(arrive - s[:, None, :]) < tau  # receiver i's own packet overlaps j's at i
            other = s[:, :, None] + d / c  # (B, N, N): sender j''s packet at receiver i
            ov = np.abs(arrive[:, :, None, :] - other[:, None, :, :]) < tau  # (B, j, j', i)
            ov &= ~eye[None, None, :, :]  # j' = i: the receiver's own packet is the deaf rule
            if s is s0:
                ov &= ~eye[None, :, :, None]  # j' = j: the packet itself
            collided |= ov.any(2)
        cause = np.full((B, N, N), OK, dtype=np.int8)
        cause[~ok] = CHANNEL
        cause[collided] = COLLISION
        cause[deaf] = DEAF
        cause[:, eye] = OK
        good = cause == OK
        # the leader's state at each follower: directly, or relayed in the frame
        t_direct = s0[:, :1] + tau + d[:, 0, 1:] / c + self.processing_s  # (B, F)
        received = good[:, 0, 1:].copy()
        delay = t_direct.copy()
        relayed = np.zeros((B, F), dtype=bool)
        if self.relay and F > 1:
            fol = s0[:, 1:]  # (B, F) followers' starts
            holds = good[:, 0, 1:] & (t_direct <= fol)  # g decoded the frame's packet before its own started
            t_relay = fol[:, :, None] + tau + d[:, 1:, 1:] / c + self.processing_s  # (B, g, i)
            via = holds[:, :, None] & good[:, 1:, 1:] & ~np.eye(F, dtype=bool)[None]
            best = np.where(via, t_relay, np.inf).min(1)  # (B, i)
            use = ~received & np.isfinite(best)
            relayed = use
            received = received | use
            close = np.where(np.eye(F, dtype=bool)[None], -np.inf, t_relay).max(1)  # the last relay's time
            delay = np.where(received, np.where(use, best, t_direct), np.maximum(t_direct, close))
        rng = d[:, 0, 1:]
        return {"received": received, "delay_s": delay, "cause": cause[:, 0, 1:], "relayed": relayed,
                "range_m": rng, "snr_db": snr if snr is not None else np.full((B, F), np.nan), "pair_cause": cause}


def frame_offsets(mac: str, u: np.ndarray, slot_s: float, jitter_s: float) -> np.ndarray:
    """Start times ``(E, P, N)`` after each broadcast instant: tdma j * slot; aloha 0 for the leader and
    jitter * u for the followers, ``u (E, P, N - 1)`` uniforms on [0, 1) (drawn for both, so the draws after them
    stay aligned)."""
    E, P, n = u.shape
    if mac == "tdma":
        return np.broadcast_to(np.arange(n + 1) * slot_s, (E, P, n + 1)).astype(float).copy()
    return np.concatenate([np.zeros((E, P, 1)), u * jitter_s], 2)


def tdma_slot(ch, offsets: np.ndarray) -> tuple[float, float]:
    """(slot [s], the rule's slot [s]) for ``channel.slot_s`` (auto: the rule) and the formation's slots."""
    rule = slot_rule_s(ch.airtime_s, max_spacing_m(offsets), ch.sound_speed_mps, ch.guard_s)
    return (rule if ch.slot_s == "auto" else float(ch.slot_s)), rule


def check_tdma(ch, offsets: np.ndarray, n_vehicles: int) -> float:
    """The TDMA slot, or ValueError naming the keys when it breaks the rule or the frame."""
    slot, rule = tdma_slot(ch, offsets)
    if slot < rule - 1e-12:
        raise ValueError(
            f"channel.slot_s={slot:g} is shorter than T_tx + d_max/c + channel.guard_s = {ch.airtime_s:.4g} + "
            f"{max_spacing_m(offsets):.4g}/{ch.sound_speed_mps:g} + {ch.guard_s:g} = {rule:.4g} s (formation.distance "
            f"sets d_max): packets would overlap in the next slot; use channel.slot_s=auto")
    if n_vehicles * slot > ch.broadcast_period_s + 1e-12:
        raise ValueError(
            f"channel.slot_s={slot:.4g}: {n_vehicles} slots take {n_vehicles * slot:.4g} s, longer than "
            f"channel.broadcast_period_s={ch.broadcast_period_s:g}; a faster modem, fewer vehicles or a longer period")
    return slot


def expected_aloha_loss(n_senders: int, airtime_s: float, period_s: float) -> float:
    """Unslotted ALOHA: the share of packets overlapped by another sender's, 1 - exp(-2 (n - 1) tau / T)."""
    return 1.0 - math.exp(-2.0 * (n_senders - 1) * airtime_s / period_s)


def decide_frame(link: Link | None, medium: Medium | None, m: int, k: int, dt: float, pos: np.ndarray,
                 received: np.ndarray, link_out: dict, packets: dict, medium_out: dict | None) -> None:
    """Broadcast m at step k, from the vehicles' positions ``(B, N, 3)``: reception of the leader's state by every
    follower written into ``received (B, T, F)`` (the loop's working mask) and its timing into ``packets``, the
    link's range and SNR into ``link_out``, the medium's causes into ``packets`` and ``medium_out``. The one
    function both loops call (the compiled loop's driver between stretches)."""
    from uuvgrukf.sim.delivery import arrival_steps

    if medium is None:  # channel=acoustic with the leader alone on the water
        rx, d, snr, delay = link.decide(m, pos[:, 0], pos[:, 1:])
        received[:, k] &= rx
    else:
        out = medium.decide(m, pos, received[:, k])
        received[:, k] = out["received"]
        d, snr, delay = out["range_m"], out["snr_db"], out["delay_s"]
        packets["cause"][:, m], packets["relayed"][:, m] = out["cause"], out["relayed"]
        medium_out["pair_cause"][:, m] = out["pair_cause"]
        believed_separation(medium_out, m, k * dt, pos, out["pair_cause"] == OK, received[:, k])
    link_out["range_m"][:, m], link_out["snr_db"][:, m] = d, snr
    packets["delay_s"][:, m], packets["arrival"][:, m] = delay, arrival_steps(k, delay, dt)


def believed_separation(medium_out: dict, m: int, t: float, pos: np.ndarray, good: np.ndarray,
                        leader_rx: np.ndarray) -> None:
    """What each follower knows of the others (issue 19 item 4), at frame m: the newest packet it holds from every
    other vehicle (a follower's own state; the leader's, direct or relayed), its position and stamp, and from them
    the separation the follower believes, |p_i - p_j(newest packet)|, next to the true one. The positions are those
    at the frame's broadcast instant (a packet's own stamp is up to a frame later; the vehicles move about 6 m in
    a frame). Writes ``medium_out["heard_age_s"] (B, P, N, N)`` [sender, receiver] (NaN: nothing heard yet),
    ``"believed_sep_m"`` and ``"true_sep_m"`` ``(B, P, F)`` (the smallest over the follower's neighbours)."""
    B, N, _ = pos.shape
    if "_heard_pos" not in medium_out:
        medium_out["_heard_pos"] = np.full((B, N, N, 3), np.nan)  # [sender, receiver]
        medium_out["_heard_t"] = np.full((B, N, N), np.nan)
    heard_pos, heard_t = medium_out["_heard_pos"], medium_out["_heard_t"]
    got = good.copy()
    got[:, 0, 1:] = leader_rx  # the leader's state reached follower i directly or by relay
    np.copyto(heard_pos, np.broadcast_to(pos[:, :, None, :], heard_pos.shape), where=got[..., None])
    heard_t[got] = t
    medium_out["heard_age_s"][:, m] = t - heard_t
    others = ~np.eye(N, dtype=bool)[None]  # (1, j, i)
    believed = np.linalg.norm(pos[:, None, :, :] - heard_pos, axis=-1)  # (B, j, i): receiver i to its copy of j
    true = np.linalg.norm(pos[:, None, :, :] - pos[:, :, None, :], axis=-1)
    # fmin ignores NaN (a neighbour not heard yet) and gives NaN only when nothing was heard at all
    medium_out["believed_sep_m"][:, m] = np.fmin.reduce(np.where(others, believed, np.nan)[:, :, 1:], axis=1)
    medium_out["true_sep_m"][:, m] = np.where(others, true, np.inf)[:, :, 1:].min(1)

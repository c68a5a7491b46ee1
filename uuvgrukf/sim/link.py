"""``channel=acoustic`` in the loop: each broadcast's reception decided per follower from the range at transmit time
(MATH §12.1, the closed forms of :mod:`uuvgrukf.kernels.acoustic`).

A mask drawn before the loop cannot depend on where the vehicles are, so for this kind the loss is decided at
each broadcast instant t_s from the *actual* positions of the leader and the follower then (not at reception:
MATH §12.6), by one function both backends call between stretches of the loop (the numba driver stops at every
broadcast, DESIGN §13's "discrete-event layer"):

    d = |p_leader(t_s) - p_follower(t_s)|,   SNR = SL - TL(d, f) - (N(f) + 10 log10 B) + 10 log10 |h|^2 + g
    received  <=>  u >= PER(SNR)  and the burst layer keeps the packet

|h|^2 (Rician, ``channel.fading``) and the log-normal gain g (``channel.lognormal_db``) are per packet and
follower, and u is a uniform, all drawn before the loop from their own stream ("link") for every episode, so
that every estimator's rows meet the same draws (common random numbers: with the same geometry they lose the same
packets) and a chunk of episodes sees what one batch would. The geometry differs between estimator rows, since a
follower that holds its slot worse stands farther off: that coupling is the point. The burst layer is the
Gilbert–Elliott mask of ``channel.loss_rate`` and ``channel.mean_burst`` on top of the physics (loss_rate 0:
none), for bursts the budget does not explain.

Timing (MATH §12.2): each packet is decoded at t_s + T_tx + d/c + T_proc, d the same range at transmit time
(:meth:`Link.decide` returns the delay; :mod:`uuvgrukf.sim.delivery` turns it into the control step of arrival).
Shapes: draws ``(B, P, F)`` (rows, broadcasts, followers); positions ``(B, 3)`` and ``(B, F, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.kernels import acoustic


@dataclass(frozen=True)
class LinkBudget:
    """The link budget's constants, from ``channel.*`` (:func:`budget`)."""

    source_level_db: float
    frequency_khz: float
    bandwidth_hz: float
    bitrate_bps: float
    n_bytes: int  # payload + header on the air
    spreading: float
    shipping: float
    wind_mps: float
    modulation: str
    min_per: float
    detect_snr_db: float | None
    airtime_s: float  # T_tx
    processing_s: float  # T_proc
    sound_speed_mps: float  # c


@dataclass(frozen=True)
class Link:
    """The budget and the per-packet draws of every batch row."""

    budget: LinkBudget
    u: np.ndarray  # (B, P, F) uniforms: received when u >= PER
    power: np.ndarray  # (B, P, F) fading |h|^2 (1: no fading)
    gain_db: np.ndarray  # (B, P, F) log-normal gain [dB] (0: off)

    def rows(self, idx) -> Link:
        return Link(self.budget, self.u[idx], self.power[idx], self.gain_db[idx])

    def decide(self, m: int, leader_xyz: np.ndarray, follower_xyz: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Broadcast number m: (received by the physics ``(B, F)`` bool, range [m], packet SNR [dB] and
        stamp-to-decode delay T_tx + d/c + T_proc [s], each ``(B, F)``)."""
        p = self.budget
        diff = follower_xyz - leader_xyz[:, None, :]
        d = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2])
        mean = acoustic.snr_db(p.source_level_db, d, p.frequency_khz, p.spreading, p.shipping, p.wind_mps,
                               p.bandwidth_hz)
        snr = acoustic.faded_snr_db(mean, self.power[:, m], self.gain_db[:, m])
        per = acoustic.per_from_snr(snr, p.bandwidth_hz, p.bitrate_bps, p.n_bytes, p.modulation, p.min_per,
                                    p.detect_snr_db)
        delay = acoustic.decode_delay_s(p.airtime_s, d, p.sound_speed_mps, p.processing_s)
        return self.u[:, m] >= per, d, snr, delay


def budget(ch) -> LinkBudget:
    """The :class:`LinkBudget` of a ``ChannelConfig`` of kind acoustic."""
    return LinkBudget(
        source_level_db=float(ch.source_level_db), frequency_khz=float(ch.frequency_khz),
        bandwidth_hz=float(ch.bandwidth_hz), bitrate_bps=float(ch.bitrate_bps),
        n_bytes=int(ch.packet_bytes + ch.header_bytes), spreading=float(ch.spreading), shipping=float(ch.shipping),
        wind_mps=float(ch.wind_mps), modulation=ch.modulation.value, min_per=float(ch.min_per),
        detect_snr_db=None if ch.detect_snr_db is None else float(ch.detect_snr_db),
        airtime_s=float(ch.airtime_s), processing_s=float(ch.processing_s), sound_speed_mps=float(ch.sound_speed_mps),
    )


def draws(ch, rng: np.random.Generator, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, |h|^2, g [dB]) of ``shape`` = (episodes, broadcasts, followers) from ``rng``: always four standard draws
    per packet (u, two normals for |h|^2, one for g), whatever the settings, so the stream stays aligned."""
    u = rng.random(shape)
    x, y, xi = rng.standard_normal(shape), rng.standard_normal(shape), rng.standard_normal(shape)
    power = acoustic.rician_power(ch.rician_k, x, y) if ch.fading.value == "rician" else np.ones(shape)
    return u, power, acoustic.lognormal_gain_db(ch.lognormal_db, xi)

"""The ``channel`` group: how packets are lost (i.i.d., bursts, none, or the acoustic link budget of MATH §12) and
the acoustic link's physics and timing keys. Its own module because the link is a concern of its own (issue 18).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from uuvgrukf.config.rules import require


class ChannelKind(enum.Enum):
    """How packets are lost: i.i.d. (``bernoulli``), in bursts (``gilbert_elliott``), never (``none``), or from
    the link budget of range, noise and fading (``acoustic``, MATH §12.1; uuvgrukf.kernels.acoustic)."""

    bernoulli = "bernoulli"
    gilbert_elliott = "gilbert_elliott"
    none = "none"
    acoustic = "acoustic"


class Modulation(enum.Enum):
    """Bit error rate of channel=acoustic (MATH §12.1): coherent BPSK or non-coherent binary FSK."""

    bpsk = "bpsk"  # Pb = 1/2 erfc(sqrt(Eb/N0))
    fsk = "fsk"  # Pb = 1/2 exp(-Eb/N0 / 2)


class Fading(enum.Enum):
    """Per-packet small-scale fading of channel=acoustic: none, or Rician |h|^2 with channel.rician_k."""

    none = "none"
    rician = "rician"


class MacKind(enum.Enum):
    """Who transmits (MATH §12.4, issue 19): the leader alone (the paper's link), or every vehicle, its own state
    each broadcast period, at a random offset (unslotted ``aloha``) or in its own slot of a frame (``tdma``)."""

    leader_only = "leader_only"
    aloha = "aloha"
    tdma = "tdma"


@dataclass(frozen=True)
class ChannelConfig:
    kind: ChannelKind = ChannelKind.bernoulli
    loss_rate: float = 0.1  # per packet and follower link (paper: 10 %); 1.0 = total loss (a fault test)
    mean_burst: float = 2.0  # mean burst length [packets], gilbert_elliott only
    broadcast_period_s: float = 4.0  # T_b [s]; an integer multiple of scenario.dt
    # optional positioning noise std on the broadcast [position m, angle rad, speed m/s, rate rad/s]
    noise: list[float] | None = None
    # kind=acoustic only (MATH §12.1-12.2); the defaults are the generic 1024-bps modem of conf/channel/acoustic.yaml
    source_level_db: float = 175.0  # SL [dB re uPa @ 1 m]
    frequency_khz: float = 25.0  # carrier f [kHz] (absorption and noise are evaluated there)
    bandwidth_hz: float = 4096.0  # B [Hz]: in-band noise N(f) + 10 log10 B
    bitrate_bps: float = 1024.0  # R [bit/s]
    packet_bytes: int = 32  # payload L [bytes] (the leader state)
    header_bytes: int = 8  # L_hdr [bytes]; PER counts 8 (L + L_hdr) bits
    preamble_s: float = 0.2  # T_pre [s]: T_tx = T_pre + 8 (L + L_hdr) / R
    processing_s: float = 0.05  # T_proc [s] after reception: decoded at t_s + T_tx + d / c + T_proc
    spreading: float = 2.0  # k in TL = k 10 log10 d + d/1000 alpha(f): 1 cylindrical, 1.5 practical, 2 spherical
    shipping: float = 0.5  # shipping activity s in [0, 1] of the noise spectrum
    wind_mps: float = 5.0  # wind speed w [m/s] of the noise spectrum
    modulation: Modulation = Modulation.bpsk  # bit error rate formula (Modulation)
    fading: Fading = Fading.rician  # per-packet fading (Fading)
    rician_k: float = 10.0  # Rician K (LOS / scatter power, linear); 0 = Rayleigh
    lognormal_db: float = 0.0  # sigma [dB] of a slow log-normal gain; 0 = off
    min_per: float = 0.0  # irreducible PER floor in [0, 1): PER' = 1 - (1 - PER)(1 - min_per)
    sound_speed_mps: float = 1500.0  # c [m/s] (sea water)
    detect_snr_db: float | None = None  # SNR [dB] below which a packet is not detected; null = the PER alone decides
    # the other kinds: a fixed stamp-to-decode delay [s] (0: fused at the broadcast instant, the paper's link);
    # kind=acoustic computes its own, T_tx + d/c + T_proc, and refuses a non-zero delay_s
    delay_s: float = 0.0
    # the shared medium (uuvgrukf.sim.medium): who transmits; under aloha / tdma every packet's timing is T_tx + d/c
    # + T_proc and the half-duplex and collision rules apply at every receiver
    mac: MacKind = MacKind.leader_only
    jitter_s: float | None = None  # aloha: a follower's offset is uniform on [0, jitter_s) per frame; null: the period
    slot_s: float | str = "auto"  # tdma: slot length [s], leader first, then followers; auto: T_tx + d_max/c + guard
    guard_s: float = 0.02  # tdma: the guard in the slot rule [s] (MATH §12.4)
    relay: bool = False  # aloha / tdma: each follower's packet carries the newest leader packet it holds

    @property
    def airtime_s(self) -> float:
        """Time on the air T_tx [s] of one packet (MATH §12.2)."""
        return self.preamble_s + 8.0 * (self.packet_bytes + self.header_bytes) / self.bitrate_bps

    def check(self) -> None:
        require(0.0 <= self.loss_rate <= 1.0, f"channel.loss_rate must be in [0, 1], got {self.loss_rate}")
        if self.kind is ChannelKind.gilbert_elliott:
            require(self.mean_burst >= 1.0, f"channel.mean_burst must be >= 1, got {self.mean_burst}")
            require(self.loss_rate == 1.0 or self.loss_rate <= self.mean_burst * (1 - self.loss_rate) + 1e-12,
                    f"channel.loss_rate={self.loss_rate} is unreachable with channel.mean_burst="
                    f"{self.mean_burst} (need loss_rate <= mean_burst / (mean_burst + 1), or 1 for total loss)")
        require(self.broadcast_period_s > 0,
                f"channel.broadcast_period_s must be > 0, got {self.broadcast_period_s}")
        if self.noise is not None:
            require(len(self.noise) == 4 and all(x >= 0 for x in self.noise),
                    "channel.noise: expected 4 non-negative std values (position, angle, speed, rate)")
        for name in ("frequency_khz", "bandwidth_hz", "bitrate_bps", "packet_bytes", "sound_speed_mps"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0, f"channel.{name} must be > 0 and finite, got {v}")
        for name, lo, hi in (("spreading", 1.0, 2.0), ("shipping", 0.0, 1.0)):
            v = getattr(self, name)
            require(lo <= v <= hi, f"channel.{name} must be in [{lo:g}, {hi:g}], got {v}")
        for name in ("header_bytes", "preamble_s", "processing_s", "wind_mps", "rician_k", "lognormal_db"):
            v = getattr(self, name)
            require(v >= 0, f"channel.{name} must be >= 0, got {v}")
        require(math.isfinite(self.delay_s) and self.delay_s >= 0,
                f"channel.delay_s must be >= 0 and finite, got {self.delay_s}")
        require(self.kind is not ChannelKind.acoustic or self.delay_s == 0,
                f"channel.delay_s={self.delay_s:g}: channel=acoustic computes each packet's delay from its airtime, "
                f"range and channel.processing_s; set channel.delay_s=0 (or use channel.processing_s)")
        if self.mac is not MacKind.leader_only:
            require(self.delay_s == 0, f"channel.delay_s={self.delay_s:g} with channel.mac={self.mac.value}: on a "
                    f"shared medium every packet takes T_tx + d/c + T_proc; set channel.delay_s=0")
            require(self.kind is not ChannelKind.none,
                    f"channel.mac={self.mac.value} needs a channel that can lose packets (channel.kind=none)")
        require(self.jitter_s is None
                or (math.isfinite(self.jitter_s) and 0 < self.jitter_s <= self.broadcast_period_s),
                f"channel.jitter_s must be in (0, channel.broadcast_period_s] or null, got {self.jitter_s}")
        require(self.slot_s == "auto" or (isinstance(self.slot_s, float) and self.slot_s > 0),
                f"channel.slot_s must be a positive number of seconds or auto, got {self.slot_s!r}")
        require(self.guard_s >= 0, f"channel.guard_s must be >= 0, got {self.guard_s}")
        require(not self.relay or self.mac is not MacKind.leader_only,
                "channel.relay=true needs followers that transmit: set channel.mac=aloha or channel.mac=tdma")
        require(0.0 <= self.min_per < 1.0, f"channel.min_per must be in [0, 1), got {self.min_per}")
        if self.kind is ChannelKind.acoustic or self.mac is not MacKind.leader_only:
            require(self.airtime_s <= self.broadcast_period_s,
                    f"channel.packet_bytes={self.packet_bytes} (+ channel.header_bytes={self.header_bytes}) at "
                    f"channel.bitrate_bps={self.bitrate_bps:g} takes {self.airtime_s:.4g} s on the air (channel."
                    f"preamble_s + 8 (packet + header) / bitrate), longer than channel.broadcast_period_s="
                    f"{self.broadcast_period_s:g}: a packet would still be on the air at the next broadcast; "
                    f"send fewer bytes, a higher bit rate or a longer period")

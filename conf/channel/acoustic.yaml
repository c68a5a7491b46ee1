# Physical acoustic link (MATH §12.1-12.2): each packet is lost with the PER of its own link budget, from the range
# at transmit time between the leader and that follower (Thorp absorption, spreading, the four-term ambient noise,
# SNR -> Eb/N0 -> BER -> PER, Rician fading), decided in the loop at the broadcast instant (uuvgrukf/sim/link.py).
# Timing: T_tx must fit channel.broadcast_period_s (checked); each packet is decoded at t_s + T_tx + d/c + T_proc,
# d the range at transmit time, and used from the first control step at or after it (MATH §12.2-12.3).
# A generic 1024-bps modem modelled on UnetStack's default DATA modem (MATH §12.2): T_tx = 0.2 + 8 (32 + 8)/1024
# = 0.51 s. A value marked CHOSEN is a modelling choice, not a sourced figure.
defaults:
  - bernoulli
  - _self_
kind: acoustic
loss_rate: 0.0           # the Gilbert-Elliott burst layer on top of the physics (with channel.mean_burst; 0: none)
source_level_db: 175.0   # CHOSEN, mid-range for small modems: the Diver6 modem manual gives 166-175 dB at
                         # 0.25-2 W; no figure for UnetStack's simulated modem was found in the search
frequency_khz: 25.0      # UnetStack's simulated channel carrier, 25 kHz (from memory of its handbook, not re-checked)
bandwidth_hz: 4096.0     # UnetStack's simulated channel bandwidth, 4096 Hz (same caveat)
bitrate_bps: 1024.0      # UnetStack default DATA modem, 1024 bps (MATH §12.2)
packet_bytes: 32         # CHOSEN: the leader state (stamp + pose + rates), the size MATH §12.2's figures use
header_bytes: 8          # UnetStack header, 8 B (MATH §12.2)
preamble_s: 0.2          # UnetStack preamble, 0.2 s (MATH §12.2)
processing_s: 0.05       # UnetStack txDelay, 0.05 s (MATH §12.2)
spreading: 2.0           # spherical, UnetStack's default (MATH §12.1); 1.5 = ns-3's "practical"
shipping: 0.5            # CHOSEN, moderate shipping (the noise check value of MATH §12.1)
wind_mps: 5.0            # CHOSEN, moderate wind (same check value)
modulation: bpsk         # CHOSEN: a coherent modem
fading: rician           # UnetStack's fading model (MATH §12.1)
rician_k: 10.0           # UnetStack default K = 10 (MATH §12.1)
lognormal_db: 0.0        # off (CHOSEN)
min_per: 0.0             # no floor (CHOSEN; UnetStack's irreduciblePER)
sound_speed_mps: 1500.0  # sea water (MATH §12.2)
detect_snr_db: null      # off: the PER formula alone decides

# Acoustic link: i.i.d. Bernoulli loss per packet and follower link (the paper: 10 %, every 4 s).
kind: bernoulli       # bernoulli | gilbert_elliott | none
loss_rate: 0.1
mean_burst: 2.0       # gilbert_elliott only [packets]
broadcast_period_s: 4.0
delay_s: 0.0          # fixed stamp-to-decode delay [s] (bernoulli, gilbert_elliott); acoustic computes its own
noise: null           # or [position m, angle rad, speed m/s, rate rad/s] std of positioning noise
# kind=acoustic only (channel=acoustic and the modem presets; MATH §12.1-12.2). The values are those of the generic
# 1024-bps modem, conf/channel/acoustic.yaml, which gives the source of each:
source_level_db: 175.0  # SL [dB re uPa @ 1 m]
frequency_khz: 25.0   # carrier [kHz]
bandwidth_hz: 4096.0  # B [Hz]
bitrate_bps: 1024.0   # R [bit/s]
packet_bytes: 32      # payload [bytes]
header_bytes: 8       # header [bytes]
preamble_s: 0.2       # [s]
processing_s: 0.05    # [s]
spreading: 2.0        # k: 1 cylindrical .. 2 spherical
shipping: 0.5         # s in [0, 1]
wind_mps: 5.0         # [m/s]
modulation: bpsk      # bpsk | fsk
fading: rician        # none | rician
rician_k: 10.0        # K (linear); 0 = Rayleigh
lognormal_db: 0.0     # sigma [dB]; 0 = off
min_per: 0.0          # PER floor in [0, 1)
sound_speed_mps: 1500.0  # c [m/s]
detect_snr_db: null   # [dB]; null = the PER alone decides
# the shared medium (issue 19, uuvgrukf/sim/medium.py): who transmits and when
mac: leader_only      # leader_only (the paper) | aloha | tdma: every vehicle sends its state each period
jitter_s: null        # aloha: a follower's offset is uniform on [0, jitter_s) per frame; null: the whole period
slot_s: auto          # tdma: slot length [s], leader first, then the followers; auto: T_tx + d_max/c + guard_s
guard_s: 0.02         # tdma: guard [s] in the slot rule (MATH §12.4, DESERT uwtdma)
relay: false          # aloha / tdma: each follower's packet carries the newest leader packet it holds

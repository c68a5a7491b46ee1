# Leader-state KF (MATH §4.3-4.4, §7). Per-component values: [position, angle, speed, rate].
transition: kinematic   # kinematic (Variant B, RK4 of eta_dot = J(eta) nu) | cv (Variant A)
backend: batched        # batched | filterpy
p0: 0.01
q: [1.0e-4, 1.0e-7, 1.0e-6, 1.0e-8]      # per control period, Variant B
q_cv: [4.0e-3, 1.0e-6, 1.0e-3, 1.0e-8]   # Variant A's own, larger Q
r_true: [1.0e-6, 1.0e-10, 1.0e-8, 1.0e-12]
r_gru_floor: [0.25, 1.0e-4, 2.5e-3, 4.0e-6]  # (0.5 m)^2, (0.01 rad)^2, (0.05 m/s)^2, (0.002 rad/s)^2; + channel.noise^2
max_coast_s: 60.0       # coasting rule: this long without a packet, the estimate is a stopped leader (pose held, rates 0)
hold: packet            # the hold estimator: packet (the last packet as it came) | stopped (its pose, rates 0)
delay_compensation: true  # a delayed packet is fused at its stamp (MATH §12.3); false: as if measured at arrival
# imm estimator: one mode per model (kinematic = Variant B | cv = Variant A), a Markov chain over them
imm_models: [kinematic, cv]
# Q per mode, [position, angle, speed, rate] each; null: q for kinematic, q_cv for cv. Default: cv is the quiet
# straight-line mode at half the kinematic Q (tuned on drawn manoeuvres; with q_cv the imm was 34-87 % worse)
imm_q: [[1.0e-4, 1.0e-7, 1.0e-6, 1.0e-8], [5.0e-5, 5.0e-8, 5.0e-7, 5.0e-9]]
imm_switch: 0.2         # probability of leaving the current mode per IMM cycle (one broadcast period)
imm_mu0: null           # initial mode probabilities (normalised); null: uniform

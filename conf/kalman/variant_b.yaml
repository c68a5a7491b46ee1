# Leader-state KF (MATH §4.3-4.4, §7). Per-component values: [position, angle, speed, rate].
transition: kinematic   # kinematic (Variant B, RK4 of eta_dot = J(eta) nu) | cv (Variant A)
backend: batched        # batched | filterpy
p0: 0.01
q: [1.0e-4, 1.0e-7, 1.0e-6, 1.0e-8]      # per control period, Variant B
q_cv: [4.0e-3, 1.0e-6, 1.0e-3, 1.0e-8]   # Variant A's own, larger Q
r_true: [1.0e-6, 1.0e-10, 1.0e-8, 1.0e-12]
r_gru_floor: [0.25, 1.0e-4, 2.5e-3, 4.0e-6]  # (0.5 m)^2, (0.01 rad)^2, (0.05 m/s)^2, (0.002 rad/s)^2; + channel.noise^2
max_coast_s: 60.0       # coasting rule: this long without a packet, the estimate stops extrapolating and holds

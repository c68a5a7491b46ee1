# Feedback-linearised plant (MATH Eq. 6, mode FL, the default) with model uncertainty Delta (MATH S2).
kind: fl                         # fl | hydro (plant=hydro: conf/plant/hydro.yaml)
substeps: 1                      # RK4 sub-steps per control period
damping: 0.1                     # Delta = -damping * eta_dot + amplitude * [...]
amplitude: 0.05                  # [m/s^2]
frequency: 0.05                  # [rad/s]
sin_weights: [1.0, 0.0, 1.0, 0.1, 0.0]
cos_weights: [0.0, 1.0, 0.0, 0.0, 0.1]
phase: 0.0                       # [rad]
# plant=hydro only (mode FL applies u_lin exactly and refuses other values):
mismatch: 0.0
tau_max: null
tau_rate_max: null
hold: tau
munk: false

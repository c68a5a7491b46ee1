# Feedback-linearised plant (MATH Eq. 6) with model uncertainty Delta (MATH S2).
substeps: 1                      # RK4 sub-steps per control period
damping: 0.1                     # Delta = -damping * eta_dot + amplitude * [...]
amplitude: 0.05                  # [m/s^2]
frequency: 0.05                  # [rad/s]
sin_weights: [1.0, 0.0, 1.0, 0.1, 0.0]
cos_weights: [0.0, 1.0, 0.0, 0.0, 0.1]
phase: 0.0                       # [rad]

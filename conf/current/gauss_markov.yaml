# A current that wanders (issue 23): speed, direction and vertical angle each a first-order Gauss-Markov process
#   x_dot = -mu (x - mean) + sigma w(t), clipped to [min, max]   (UUV Simulator's current model)
# integrated exactly per control step from its own seeded stream per episode; stationary standard deviation
# sigma / sqrt(2 mu), correlation time 1 / mu. A component may also be a plain number (constant).
# The values are CHOSEN, not sourced: the paper's mean current (0.3 m/s towards 30 deg, level) wandering by
# 0.05 m/s in speed (correlation time 300 s), 20 deg in direction (600 s) and 1 deg in vertical angle (300 s).
enabled: true
speed:                    # V_c [m/s]
  mean: 0.3
  sigma: 0.004082         # 0.05 m/s stationary std: 0.05 sqrt(2 mu)
  mu: 0.003333            # 1 / 300 s
  min: 0.0
  max: 0.6
variation: 0.0            # the paper's slow sine on the speed (off: the process is the variation)
variation_frequency: 0.01 # [rad/s]
direction_deg:            # beta_c [deg]
  mean: 30.0
  sigma: 1.1547           # 20 deg stationary std: 20 sqrt(2 mu)
  mu: 0.0016667           # 1 / 600 s
  min: -60.0
  max: 120.0
vertical_deg:             # alpha_c [deg]
  mean: 0.0
  sigma: 0.08165          # 1 deg stationary std
  mu: 0.003333            # 1 / 300 s
  min: -3.0
  max: 3.0
time_constants_s: [20.0, 5.0, 5.0]  # 1/K_c for surge, sway, heave
profile: null             # e.g. [[10.0, 1.0], [50.0, 0.3]]: full speed above 10 m, 30 % below 50 m, linear between

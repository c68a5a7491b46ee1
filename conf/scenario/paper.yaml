# The paper's spiral dive (MATH S1, §7). Units: m, rad, s.
duration_s: 1500.0   # simulated time (FROM-SOURCE)
dt: 0.1              # control period T = the simulation step
radius: 50.0         # spiral radius R_t
yaw_rate: 0.03       # planned yaw rate r [rad/s] (U = R_t r = 1.5 m/s)
dive_rate: 0.1       # dive rate w_z [m/s]
start: [0.0, 0.0, 10.0, 0.0]   # leader start x, y, z, psi
pitch_on_path: true  # theta_1d = -atan(w_z / U); false: 0
followers_init:      # [x, y, z, theta, psi, u] of UUV2, UUV3
  - [-12.0, -9.0, 12.0, 0.0, 0.0, 1.5]
  - [-6.0, 10.0, 8.0, 0.0, 0.0, 1.5]

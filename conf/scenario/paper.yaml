# The paper's spiral dive (MATH S1, §7), and the nominal values and ranges of every other kind of leader plan
# (conf/scenario/<kind>.yaml select a kind). Units: m, rad, s.
kind: spiral         # spiral | lawnmower | waypoints | yoyo | random | replay
duration_s: 1500.0   # simulated time (FROM-SOURCE); null (scenario=replay): the track's length
dt: 0.1              # control period T = the simulation step
radius: 50.0         # spiral radius R_t
yaw_rate: 0.03       # planned yaw rate r [rad/s] (U = R_t r = 1.5 m/s)
dive_rate: 0.1       # dive rate w_z [m/s]
start: [0.0, 0.0, 10.0, 0.0]   # leader start x, y, z, psi
pitch_on_path: true  # theta_1d = -atan(w_z / U); false: 0
followers_init:      # [x, y, z, theta, psi, u] of UUV2, UUV3
  - [-12.0, -9.0, 12.0, 0.0, 0.0, 1.5]
  - [-6.0, 10.0, 8.0, 0.0, 0.0, 1.5]
speed: 1.5           # U [m/s] of every kind but the spiral (U = R_t |r|): a REMUS-class vehicle
yaw_rate_max: 0.05   # the tightest turn the vehicle flies [rad/s]: turn radii >= speed / yaw_rate_max
yaw_accel_max: 0.01  # plan switches are smoothed so that |r_dot| <= this [rad/s^2]
pitch_rate_max: 0.02 # ... and |theta_dot| <= this [rad/s]
min_switch_s: 2.0    # the shortest smoothing of a switch [s]
lawnmower:           # straight legs joined by 180-degree turns of alternating direction
  leg_length_m: 200.0
  turn_radius_m: 40.0
  dive_rate: 0.0
  leg_length_range: [100.0, 300.0]   # drawn plans (evaluate.leader=drawn, generate.families)
  turn_radius_range: [30.0, 60.0]
waypoints:           # a route through random waypoints in a box centred on the start
  box_m: 600.0
  leg_min_m: 50.0
  leg_max_m: 300.0
  turn_radius_m: 40.0
  turn_radius_range: [30.0, 60.0]
yoyo:                # depth cycling at a bounded dive angle
  depth_min_m: 10.0
  depth_max_m: 40.0
  dive_angle_deg: 15.0
  legs: false        # true: the heading follows the lawnmower's legs and turns
  depth_span_range: [20.0, 50.0]
  dive_angle_range: [8.0, 20.0]
random:              # unplanned manoeuvres: piecewise-constant yaw and dive rate
  switch_mean_s: 60.0
  yaw_rate_max: 0.05
  dive_rate_max: 0.1
  depth_range: [5.0, 100.0]
replay:              # a recorded track as the leader (scenario=replay; README "A recorded leader")
  path: null         # CSV or Parquet: t, x, y, z [, psi, theta] (latlon: t, lat, lon, depth [, heading, pitch])
  latlon: false      # lat, lon [deg] to the tangent plane at the first fix; depth [m, down]
  angles: rad        # rad | deg: unit of psi, theta (heading, pitch), checked against the track's course
  attitude: path     # path: heading = the smoothed course, pitch = -atan(z_dot / U) | recorded: the log's
  mode: track        # track: the leader flies it with its controller | kinematic: the leader is the recorded motion
  start_s: 0.0       # the run starts this far into the track [s]
  smooth_s: 40.0     # smoother's cut-off period [s] (half amplitude there; 98 % at twice it)
  max_gap_s: 30.0    # longer intervals between usable rows are refused; shorter ones bridged [s]
  max_speed_mps: 3.0 # a sample interval faster than this is a jump [m/s]
  jumps: smooth      # smooth: spread over jump_window_s before it | refuse
  jump_window_s: 300.0

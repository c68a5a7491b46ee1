# Leader episodes: episode 0 is the scenario config (the paper's); the others draw from these ranges.
episodes: 64
splits: [0.7, 0.15, 0.15]      # train, val, test (episode 0 is always test)
radius: [30.0, 80.0]           # R_t [m]
yaw_rate: [0.02, 0.04]         # |r| [rad/s]
both_directions: true          # draw left- and right-hand spirals (a left turn is a mirrored right turn)
dive_rate: [0.05, 0.15]        # w_z [m/s]
start_xy: [-100.0, 100.0]      # [m]
start_depth: [5.0, 30.0]       # z_0 [m]
current_speed: [0.0, 0.5]      # V_c [m/s] (direction uniform); current=gauss_markov: each episode's process means
plant_phase: [0.0, 6.283185307179586]
families: [paper]              # leader families mixed in the dataset: paper, lawnmower, waypoints, yoyo, random, replay
tracks: null                   # recorded tracks, a glob of CSV/Parquet files: the family replay cuts windows from them

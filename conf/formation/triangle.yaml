# Leader-follower triangle (MATH Eq. 31): offsets fixed in the leader's heading frame.
distance: 10.0   # L [m]
angle_deg: 30.0  # formation angle beta_f: UUV2 aft-port, UUV3 aft-starboard
offsets: null    # or a list of [rho_x, rho_y, dz] per follower (any number; then set scenario.followers_init)

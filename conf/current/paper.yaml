# Ocean current (MATH Eq. 3-5) and its disturbance on the linearised plant (MATH §2.6).
enabled: true
speed: 0.3                # V_c [m/s]
variation: 0.2            # V_c(t) = speed (1 + variation sin(variation_frequency t))
variation_frequency: 0.01 # [rad/s]
direction_deg: 30.0       # beta_c
vertical_deg: 0.0         # alpha_c
time_constants_s: [20.0, 5.0, 5.0]  # 1/K_c for surge, sway, heave
profile: null             # [[depth_m, factor], ...]: the speed scaled by depth (README "Currents that change")

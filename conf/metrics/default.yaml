# Metric settings (DESIGN §9).
t0_s: 100.0               # metrics after the initial transient
band_position: 0.1        # settling band, ideal communication [m]
band_position_loss: 0.4   # with packet loss [m]
band_angle: 0.02
band_speed: 0.05
band_rate: 0.01

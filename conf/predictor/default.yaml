# GRU leader-state predictor (DESIGN §6, MATH §4.2, §6).
features: increment    # increment (ours) | absolute (the paper's reading)
hidden: 128
layers: 1
window: 10             # W samples at the broadcast spacing
sample_period_s: 4.0
symmetric: true        # mirror-equivariant prediction: f(x) averaged with the mirror of f(mirrored x)
target: next           # next (the paper's design) | residual (conf/predictor/residual.yaml)
history: plain         # plain | flagged (goes with target=residual)
horizons_s: [4.0]      # residual: direct heads at 1, 2, ... sample periods
variance: false        # residual: a variance head (Gaussian negative log-likelihood)
gain: calibrated      # residual: gru_kf weighs the residual by its validation slope (calibrated) or Q/(Q+R) (qr)

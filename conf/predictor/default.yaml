# GRU leader-state predictor (DESIGN §6, MATH §4.2, §6).
features: increment    # increment (ours) | absolute (the paper's reading)
hidden: 128
layers: 1
window: 10             # W samples at the broadcast spacing
sample_period_s: 4.0
symmetric: true        # mirror-equivariant prediction: f(x) averaged with the mirror of f(mirrored x)

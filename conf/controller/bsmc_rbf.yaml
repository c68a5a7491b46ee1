# Backstepping sliding-mode control with RBF compensation (MATH Eq. 7-29, §7). Needs h (c1 + k) > 1/4.
c1: 0.04
k: 0.04
h: 3.5
beta: 0.05            # switching gain
phi: 0.05             # boundary layer
switching: sat        # sat | tanh | sign
centres: [-2.0, -1.0, 0.0, 1.0, 2.0]
width: 2.0
w0: 0.02              # initial RBF weights (FROM-SOURCE)
gamma: 5.0
sigma: 0.0            # sigma-modification (0: the paper's law)
compensate_current: false  # MATH A4
rbf: true             # RBF compensation (Eq. 20-21, 27); false: the ablation without it

# The second predictor design (issue: estimators for a manoeuvring leader): the residual of the kinematic
# prediction at 4, 8, 12 and 16 s, from a flagged history of 20 samples (uuvgrukf.predictor.residual).
# It brings its own training schedule (conf/train/residual.yaml); `train=paper` after it restores the paper's.
defaults:
  - default
  - override /train@_global_.train: residual
  - _self_
window: 20
target: residual
history: flagged
horizons_s: [4.0, 8.0, 12.0, 16.0]

# @package _global_
# The paper's setting: one paper-scenario trajectory, absolute features, trained on its first 80 % of windows.
generate:
  episodes: 1
predictor:
  features: absolute
  symmetric: false    # absolute features are not mirror-symmetric
train:
  single_trajectory: true
  train_fraction: 0.8
paths:
  dataset: data/paper/leader.parquet
  model: data/paper/gru.pt

# @package _global_
# Seconds-long runs for tests and smoke checks, through the real code path.
scenario:
  duration_s: 60.0
generate:
  episodes: 6
predictor:
  hidden: 8
  window: 3
train:
  epochs: 2
  batch_size: 8
  warmup_epochs: 0
evaluate:
  episodes: 2
metrics:
  t0_s: 20.0

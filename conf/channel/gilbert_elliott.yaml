# Bursty link: two-state Gilbert model with the given stationary loss rate and mean burst length.
defaults:
  - bernoulli
  - _self_
kind: gilbert_elliott
mean_burst: 3.0

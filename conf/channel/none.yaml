# A perfect link (every broadcast received).
defaults:
  - bernoulli
  - _self_
kind: none
loss_rate: 0.0

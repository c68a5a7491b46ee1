# Unplanned manoeuvres: yaw and dive rate piecewise constant, switching every 60 s on average.
defaults:
  - paper
  - _self_
kind: random

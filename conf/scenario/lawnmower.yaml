# Survey legs: 200 m straight legs joined by 180-degree turns of 40 m radius, alternating direction.
defaults:
  - paper
  - _self_
kind: lawnmower

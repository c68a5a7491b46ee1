# Constant heading with the depth cycling between 10 m and 40 m at a 15-degree dive angle.
defaults:
  - paper
  - _self_
kind: yoyo

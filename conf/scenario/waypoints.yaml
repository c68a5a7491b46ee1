# A route through random waypoints in a 600 m box: turn towards the next waypoint, then a straight leg.
defaults:
  - paper
  - _self_
kind: waypoints

# A recorded vehicle's track as the leader: scenario=replay scenario.replay.path=track.csv (README "A recorded
# leader": the columns, units, cleaning rules and modes). The run lasts the track's length unless set.
defaults:
  - paper
  - _self_
kind: replay
duration_s: null     # the track's length from scenario.replay.start_s

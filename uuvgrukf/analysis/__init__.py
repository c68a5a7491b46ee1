"""Analysis of recorded rollouts: metrics per follower and statistics over episodes (pure numpy/pandas)."""

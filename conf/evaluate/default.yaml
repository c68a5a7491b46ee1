# Monte Carlo evaluation (DESIGN §8).
episodes: 20
estimators: [ideal, hold, kf, gru, gru_kf]   # also: hybrid (needs predictor=residual)
leader: nominal        # nominal: every episode flies the scenario's plan | drawn: each draws its own
save_timeseries: 1
chunk_episodes: null   # e.g. 10 to bound memory (~11 MB per episode x estimator at 1500 s); same results
progress: true

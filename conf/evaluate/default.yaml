# Monte Carlo evaluation (DESIGN §8).
episodes: 20
estimators: [ideal, hold, kf, gru, gru_kf]
save_timeseries: 1
progress: true

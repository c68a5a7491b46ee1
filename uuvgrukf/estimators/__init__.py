"""Leader-state estimators (DESIGN §5) and their Kalman-filter backends."""

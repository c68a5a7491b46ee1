"""The GRU leader-state predictor: features, model and the paper's training schedule (DESIGN §6)."""

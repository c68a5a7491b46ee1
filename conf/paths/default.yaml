dataset: data/leader.parquet
model: data/models/gru.pt

# The residual design's own schedule (issue 20; predictor=residual selects it): AdamW, a linear warm-up and a
# cosine decay per batch, batches of 256 reshuffled every epoch, up to 60 epochs with early stopping on the
# validation loss and the best validation epoch's weights kept. The paper's schedule (train=paper) gives about
# two epochs of real learning (x0.1 every 2 epochs), which under-trains this design.
defaults:
  - paper
  - _self_
epochs: 60
lr: 2.0e-3
optimizer: adamw
weight_decay: 1.0e-2   # decoupled (AdamW), on weight tensors only
schedule: cosine
warmup_epochs: 2
lr_min: 2.0e-5
batch_size: 256
drop_last: false
reshuffle: true
patience: 8
keep_best: true

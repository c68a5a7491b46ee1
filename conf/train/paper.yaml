# The paper's MATLAB training settings ported to PyTorch (MATH §6).
epochs: 5
lr: 1.0e-3
lr_step: 2          # piecewise: x lr_gamma every lr_step epochs (stepped per epoch)
lr_gamma: 0.1
batch_size: 16
drop_last: true
clip: 1.0           # per-parameter L2 gradient threshold ('l2norm')
weight_decay: 1.0e-4
shuffle: true       # one seeded shuffle ('once')
single_trajectory: false
train_fraction: 0.8
mirror: false       # also fit on the mirror image of every window (left <-> right turn); doubles training
loss_rate_range: [0.0, 0.5]  # residual predictor: random-mask training at a loss rate drawn in this range
optimizer: adam     # coupled L2 on the weights (MATLAB adam + L2Regularization)
schedule: step      # step | cosine | plateau
warmup_epochs: 0
lr_min: 0.0         # cosine: the floor
patience: null      # early stopping: epochs without a better validation loss (null: run every epoch)
keep_best: false    # keep the best validation epoch's weights (false: the last epoch's)
reshuffle: false    # a new batch order every epoch (false: one shuffle, 'once')
input_noise: null   # [position m, angle rad, speed m/s, rate rad/s] std on the training histories' packets
episodes: null      # fit on the first N train episodes only (learning curves); null: all of them

# Acoustic link: i.i.d. Bernoulli loss per packet and follower link (the paper: 10 %, every 4 s).
kind: bernoulli       # bernoulli | gilbert_elliott | none
loss_rate: 0.1
mean_burst: 2.0       # gilbert_elliott only [packets]
broadcast_period_s: 4.0
noise: null           # or [position m, angle rad, speed m/s, rate rad/s] std of positioning noise

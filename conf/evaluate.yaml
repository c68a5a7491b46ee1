# Primary config of `uuvgrukf evaluate`. Every stage composes the same groups, so a run's config is complete.
defaults:
  - scenario: paper
  - formation: triangle
  - plant: fl
  - current: paper
  - controller: bsmc_rbf
  - channel: bernoulli
  - kalman: variant_b
  - predictor: default
  - train: paper
  - generate: default
  - metrics: default
  - evaluate: default
  - paths: default
  - _self_
  - optional experiment: null
  - optional debug: null

seed: 0
threads: null  # torch/BLAS threads; null = all cores for one run, 1 per job under a parallel launcher

hydra:
  run:
    dir: data/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: data/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    name: evaluate
    chdir: false

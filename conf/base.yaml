# The config every stage composes (each primary config, e.g. conf/evaluate.yaml, extends it): the same groups,
# so a run's config is complete whichever stage wrote it.
defaults:
  - scenario: paper
  - formation: triangle
  - plant: fl
  - current: paper
  - controller: bsmc_rbf
  - channel: bernoulli
  - kalman: variant_b
  - train: paper
  - predictor: default  # after train: predictor=residual selects train=residual (its own defaults list)
  - generate: default
  - metrics: default
  - evaluate: default
  - paths: default
  - sim: default
  - _self_
  - experiment: null  # a preset under conf/experiment/ (a misspelt name is an error, not ignored)
  - debug: null

seed: 0
threads: null  # torch/BLAS/loop threads; null = the physical cores of the process's affinity, 1 per parallel job

hydra:
  sweep:
    subdir: ${hydra.job.num}
  job:
    chdir: false

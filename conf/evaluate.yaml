# Primary config of `uuvgrukf evaluate`: the shared base (conf/base.yaml) plus the job name and its run directory (data/runs/) and sweeps (data/sweeps/).
defaults:
  - base
  - _self_

hydra:
  run:
    dir: data/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: data/sweeps/${now:%Y-%m-%d_%H-%M-%S}
  job:
    name: evaluate

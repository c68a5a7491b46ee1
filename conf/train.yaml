# Primary config of `uuvgrukf train`: the shared base (conf/base.yaml) plus the job name and where Hydra keeps its logs.
defaults:
  - base
  - _self_

hydra:
  run:
    dir: data/logs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: data/logs/train-multirun/${now:%Y-%m-%d_%H-%M-%S}
  job:
    name: train

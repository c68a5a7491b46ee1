# Primary config of `uuvgrukf generate`: the shared base (conf/base.yaml) plus the job name and where Hydra keeps its logs.
defaults:
  - base
  - _self_

hydra:
  run:
    dir: data/logs/generate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: data/logs/generate-multirun/${now:%Y-%m-%d_%H-%M-%S}
  job:
    name: generate

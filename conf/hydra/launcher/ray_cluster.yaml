# Ray, joining an existing cluster (`ray start --head` elsewhere): `-m hydra/launcher=ray_cluster`.
# Workers on a cluster need absolute output paths: also pass hydra.sweep.dir=/shared/abs/path and absolute
# paths.dataset / paths.model (DESIGN §10). Ray 2.6x has no local_mode.
defaults:
  - ray
ray:
  init:
    address: auto
    object_store_memory: null
  remote:
    num_cpus: 1

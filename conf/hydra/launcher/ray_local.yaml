# Ray, starting a new local cluster (pip install -e ".[ray,sweep]" in one pip call): `-m hydra/launcher=ray_local`.
defaults:
  - ray
ray:
  init:
    address: null
    num_cpus: null
  remote:
    num_cpus: 1

# submitit on this machine (try the SLURM set-up without a cluster): `-m hydra/launcher=local_submitit`.
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
mem_gb: 4

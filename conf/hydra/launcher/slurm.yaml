# SLURM through submitit (pip install -e ".[slurm]"): `uuvgrukf evaluate -m hydra/launcher=slurm ...`.
# Each sweep job is one SLURM array task with one CPU (uuvgrukf runs jobs of parallel launchers with 1 thread).
# Site-specific keys (partition, account, qos) are plain overrides: hydra.launcher.partition=cpu
defaults:
  - submitit_slurm
timeout_min: 120
cpus_per_task: 1
mem_gb: 8
nodes: 1
tasks_per_node: 1
array_parallelism: 64

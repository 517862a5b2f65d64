# One SLURM job per run through submitit (set partition/account for your cluster):
#   python -m experiments.run sweep=paper hydra/launcher=slurm hydra.launcher.partition=cpu
defaults:
  - submitit_slurm
  - _self_
timeout_min: 240
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 64
setup:
  - export OMP_WAIT_POLICY=PASSIVE
  - export TQDM_DISABLE=1

# @package _global_
# The paper-style grid: every link count 3-10 x horizons 20, 40, 60 x library sizes 1, 6, 21
# (72 runs). Locally in parallel, or on a SLURM cluster:
#   python -m experiments.run sweep=paper hydra/launcher=joblib
#   python -m experiments.run sweep=paper hydra/launcher=slurm hydra.launcher.partition=cpu
# equivalent to: python -m experiments.run -m swimmer.n_links=3,4,5,6,7,8,9,10
#                    receding.horizon=20,40,60 library.size=1,6,21
name: paper
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,4,5,6,7,8,9,10
      receding.horizon: 20,40,60
      library.size: 1,6,21

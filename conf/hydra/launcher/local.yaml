# Parallel runs on this machine through joblib (one process per run):
#   python -m experiments.run sweep=smoke experiment=tiny hydra/launcher=local
defaults:
  - joblib
  - _self_
n_jobs: 2

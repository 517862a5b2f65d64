# @package _global_
# A seconds-long sweep (4 tiny runs) to try the launchers:
#   python -m experiments.run experiment=tiny sweep=smoke hydra/launcher=joblib
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,4
      library.size: 1,2

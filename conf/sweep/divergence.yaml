# @package _global_
# Divergence vs. library size under surprise target jumps, with and without angular-velocity
# limits, for 3, 5 and 10 links (36 runs of 256 episodes each):
#   python -m experiments.run experiment=divergence sweep=divergence hydra/launcher=joblib
name: divergence
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      library.size: 1,2,6,11,21,41
      evaluate.limits.angular_velocity: null,2.0

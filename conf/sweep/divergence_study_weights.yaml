# @package _global_
# The divergence study's test of "the target offset dominates the nearest neighbour": the
# base-ahead 21-trajectory library of seed 0 at 3 and 5 links with the target offset weighted
# 0.1-3 in the raw and wrapped metrics, no limits (16 runs):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study_weights
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      evaluate.metric: raw,wrapped
      evaluate.target_weight: 0.1,0.3,1.0,3.0
      swimmer.n_links: 3,5
      library.base: ahead
      library.size: 21
      library.seed: 0

# @package _global_
# The divergence study's metric check: the base-ahead libraries without limits under the
# paper's raw Euclidean metric on unwrapped angles (45 runs):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study_raw
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      evaluate.metric: raw
      swimmer.n_links: 3,5,10
      library.base: ahead
      library.size: 1,6,11,21,41
      library.seed: 0,1,2

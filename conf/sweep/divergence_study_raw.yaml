# @package _global_
# The divergence study's metric check: the base-ahead libraries without limits under the
# paper's raw Euclidean metric on unwrapped angles, the plant in 1 and (the integrator check)
# 5 RK4 substeps (90 runs):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study_raw
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      evaluate.metric: raw
      evaluate.substeps: 1,5
      swimmer.n_links: 3,5,10
      library.base: ahead
      library.size: 1,6,11,21,41
      library.seed: 0,1,2

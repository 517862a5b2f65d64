# @package _global_
# The RLPy/GRL variant's integrator check: its libraries without limits, the episodes with
# the plant in 5 RK4 substeps (12 runs):
#   python -m experiments.run -m experiment=divergence_rlpy sweep=divergence_rlpy_substeps
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      evaluate.substeps: 5
      swimmer.n_links: 3,5
      library.base: ahead,behind
      library.size: 1,6,21
      library.seed: 0

# @package _global_
# A check of the divergence study (docs/studies/divergence.md, limit_rules), 6 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_torque_substeps
# The 10-link single trajectories of every base, library seed 2, under the torque limit with
# the wrapped policy, the plant in 1 and in 5 RK4 substeps (evaluate.substeps): is a
# torque-limited divergence the integrator's?
name: divergence_check_torque_substeps
evaluate:
  metric: wrapped
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: torque
      evaluate.substeps: 1,5
      swimmer.n_links: 10
      library.base: ahead,aside,behind
      library.seed: 2
      library.size: 1

# @package _global_
# A check of the divergence study (docs/studies/divergence.md, branch_check): 21-trajectory
# libraries of the base, 10 rest starts and 10 branches (started on the rest starts'
# trajectories while they swim, library.branch_fraction=0.5), no refinement (36 runs):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_branch
name: divergence_check_branch
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none,angular_velocity
      swimmer.n_links: 5,10
      library.base: ahead,aside,behind
      library.seed: 0,1,2
      library.size: 21
      library.refine_fraction: 0
      library.grow: "[]"
      library.branch_fraction: 0.5

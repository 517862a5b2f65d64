# @package _global_
# A check of the divergence study (docs/studies/divergence.md; refine_check and branch_check):
# 21-trajectory libraries of the base and 20 rest starts, no refinement (36 runs; the rest
# starts are the study's, read from the trajectory store):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_rest
name: divergence_check_rest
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

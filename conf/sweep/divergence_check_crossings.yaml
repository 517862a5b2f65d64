# @package _global_
# A check of the divergence study (docs/studies/divergence.md, jump_crossings), 90 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_crossings
# The study's 10-link libraries (every seed, base and size, read from the trajectory store)
# under the angular-velocity limit with the wrapped policy, once with the study's divergence
# bounds and once with the torque bound lifted (1e12 N m, the other bounds kept): the steps
# table keeps the episodes whose torque crossed 100 N m (evaluate.steps_of=torque), for
# analysis.studies.divergence.jump_crossings to take each crossing apart.
name: divergence_check_crossings
outputs: [episodes, steps]
evaluate:
  metric: wrapped
  steps_of: torque
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: angular_velocity
      evaluate.bounds.max_torque: 100.0,1.0e12
      swimmer.n_links: 10
      library.base: ahead,aside,behind
      library.size: 1,6,11,21,41
      library.seed: 0,1,2

# @package _global_
# Libraries of the limited swimmer (sweep=library_growth_limited: every trajectory swum and
# every refined start placed under the 2 rad/s angular-velocity limit) with the library
# controller's gain cap of 10 (evaluate.gain_cap: 10, the default before 5; docs/design.md §5
# "Gain cap"), 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_capped
name: library_growth_limited_capped
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
    - {torque: null, angular_velocity: 2.0}
evaluate:
  gain_cap: 10.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

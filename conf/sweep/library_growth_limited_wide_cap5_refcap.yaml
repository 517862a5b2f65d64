# @package _global_
# sweep=library_growth_limited_cap5_refcap's libraries on the second schedule
# (+evaluate/targets=wide), 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_wide_cap5_refcap
defaults:
  - /evaluate/targets: wide

name: library_growth_limited_wide_cap5_refcap
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
    - {torque: null, angular_velocity: 2.0}
  refine_gain_cap: 5.0
evaluate:
  gain_cap: 5.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

# @package _global_
# build_library's default at 10 links (docs/design.md §5, "A library of the limited swimmer"):
# every trajectory swum and every refined start placed under the 2 rad/s limit, the default
# gain cap (evaluate.gain_cap: 5), the divergence study's episodes, 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_cap5
name: library_growth_limited_cap5
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
    - {torque: null, angular_velocity: 2.0}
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

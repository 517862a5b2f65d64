# @package _global_
# sweep=library_growth_limited_cap5 (build_library's default at 10 links) with every library
# trajectory solved at a receding horizon of 80 steps (4 s) instead of the study's 40; the
# study's episodes, 20 runs at 10 links (docs/studies/library_growth.md):
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_cap5_h80
# and on the second schedule with +evaluate/targets=wide.
name: library_growth_limited_cap5_h80
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
    - {torque: null, angular_velocity: 2.0}
receding:
  horizon: 80
evaluate:
  gain_cap: 5.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

# @package _global_
# sweep=library_growth_limited_cap5's ladder (build_library's default at 10 links: swum and
# refined under the 2 rad/s limit, gain cap 5) refined on the second schedule instead of the
# study's (conf/evaluate/targets/wide.yaml loaded into `targets`), evaluated on the second
# schedule's episodes; with +evaluate/targets=study on the study's. 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_wide_trained_cap5
defaults:
  - /evaluate/targets@targets: wide

name: library_growth_limited_wide_trained_cap5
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

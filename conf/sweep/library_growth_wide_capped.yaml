# @package _global_
# The second schedule (sweep=library_growth_wide's episodes, +evaluate/targets=wide) with the
# library controller's gain cap of 10 (evaluate.gain_cap: 10, the default before 5;
# docs/design.md §5 "Gain cap"), 32 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_wide_capped
defaults:
  - /evaluate/targets: wide

name: library_growth_wide_capped
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
evaluate:
  gain_cap: 10.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 1,6,11,21,41,81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

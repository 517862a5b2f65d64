# @package _global_
# The default ladder with the library controller's gain cap of 10 (evaluate.gain_cap: 10, the
# default before 5; docs/design.md §5 "Gain cap"), 32 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_capped
# The same libraries as sweep=library_growth and the 481/641 runs beside it (every
# trajectory and refinement step from the trajectory store; refinement's training episodes run
# the stored gains as they are), on the divergence study's episodes, with no library point's
# gain acting above 10 times the library's median gain norm.
name: library_growth_capped
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321, 361, 401, 441, 481, 521, 561, 601, 641]
evaluate:
  gain_cap: 10.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161,321,641
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

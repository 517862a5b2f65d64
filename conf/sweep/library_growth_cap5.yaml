# @package _global_
# The default ladder of libraries swum without limits (build_library's default below 4 links)
# with the library controller's default gain cap (evaluate.gain_cap: 5, docs/design.md §5
# "Gain cap"); at 3 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_cap5 \
#       swimmer.n_links=3 library.size=6,11,21,41
name: library_growth_cap5
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321, 361, 401, 441, 481, 521, 561, 601, 641]
evaluate:
  gain_cap: 5.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161,321,641
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

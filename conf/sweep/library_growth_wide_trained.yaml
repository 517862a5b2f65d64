# @package _global_
# The control of sweep=library_growth_wide, 24 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_wide_trained
# The same ladder grown with the second schedule as `targets` (conf/evaluate/targets/wide.yaml
# loaded into `targets`): refined on training episodes of that schedule and evaluated on the
# same episodes as sweep=library_growth_wide's. Do libraries stop improving on a schedule
# because they were refined on another one? (docs/studies/library_growth.md)
defaults:
  - /evaluate/targets@targets: wide

name: library_growth_wide_trained
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

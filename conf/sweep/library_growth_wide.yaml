# @package _global_
# Issue 31's second schedule, 32 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_wide
# The divergence study's grown libraries (sweep=library_growth's ladder, sizes 1 to 321, every
# trajectory and refinement step from the trajectory store) on episodes they were not refined
# on (+evaluate/targets=wide; the refinement's training episodes stay the study's `targets`):
# the first target 2-8 m away in any direction, jumps at steps 100 and 220 to 1.5-6 m from
# the nose in any direction. Online receding-horizon DDP on the same episodes: sweep=online_wide.
defaults:
  - /evaluate/targets: wide

name: library_growth_wide
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 1,6,11,21,41,81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

# @package _global_
# Issue 31's first measurement: the divergence study's libraries grown past 41 trajectories
# (81, 161, 321) along the same ladder continued in steps of 40 (library.grow), half of each
# size step refined where the smaller library failed (one round of 64 training episodes);
# the study's 41-trajectory libraries come from the trajectory store. 12 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth
name: library_growth
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

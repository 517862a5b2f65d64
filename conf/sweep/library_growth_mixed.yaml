# @package _global_
# Refinement trained under both limit settings, 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_mixed
# The study's ladder (sweep=library_growth) with every growth step's training episodes run
# twice, without limits and under the 2 rad/s angular-velocity limit, half of the step's
# refined starts placed where the library fails in each (library.refine_limits); the
# trajectories are swum without limits as before. Does the library's gap under the limit
# close when refinement sees the states the limited swimmer visits?
# (docs/studies/library_growth.md, "Refinement trained under the limit")
name: library_growth_mixed
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  refine_limits:
    - {torque: null, angular_velocity: null}
    - {torque: null, angular_velocity: 2.0}
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161,321
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

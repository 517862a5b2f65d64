# @package _global_
# Libraries of the limited swimmer throughout, 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited
# The study's ladder with every trajectory swum under the 2 rad/s angular-velocity limit
# (library.limits) and every growth step's refined starts placed where the library fails
# under that limit (library.refine_limits): the libraries swum under the limit of
# `sweep=library_growth library.limits.angular_velocity=2.0` were refined on failures without
# it, starts the limited swimmer never reaches. (docs/studies/library_growth.md)
name: library_growth_limited
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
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

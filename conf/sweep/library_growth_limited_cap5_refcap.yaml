# @package _global_
# sweep=library_growth_limited_cap5 with refinement's training episodes run by the controller
# with the default gain cap (library.refine_gain_cap: 5) instead of the stored gains as they
# are: whether refined starts placed where the capped controller fails make better libraries
# (docs/studies/library_growth.md, "Refinement with the cap"), 28 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_limited_cap5_refcap
name: library_growth_limited_cap5_refcap
library:
  grow: [6, 11, 21, 41, 81, 121, 161, 201, 241, 281, 321]
  limits: {torque: null, angular_velocity: 2.0}
  refine_limits:
    - {torque: null, angular_velocity: 2.0}
  refine_gain_cap: 5.0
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

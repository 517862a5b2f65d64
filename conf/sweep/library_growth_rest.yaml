# @package _global_
# The alternative to growing by refinement, 24 runs at 10 links:
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_rest
#   python -m experiments.run -m experiment=divergence_study sweep=library_growth_rest \
#       +evaluate/targets=wide
# Libraries of the base and rest starts alone (refine=None in rhddp.build_library), sizes 6
# to 161: the rest starts of sweep=library_growth's libraries, all in the trajectory store,
# on the study's episodes and on the second schedule's (docs/studies/library_growth.md).
name: library_growth_rest
library:
  refine_fraction: 0.0
  grow: []
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.size: 6,11,21,41,81,161
      limits: none,angular_velocity
      library.seed: 0,1
      swimmer.n_links: 10
      library.base: ahead

# @package _global_
# The divergence study's episodes (paper §4) at the paper's horizon N = 40, one library:
#   python -m experiments.run experiment=divergence_paper library.size=21
# The whole study, as `python -m analysis.all` runs it, is experiment=divergence_study
# (nested libraries through the trajectory store, three base trajectories, the limits and
# metrics as factors) with its four sweeps: docs/pipeline.md, "The divergence study".
# Why N = 40: at N = 30 the base trajectory - a straight swimmer at rest with its target
# straight ahead - is a local optimum of DDP: it never starts swimming, and the
# single-trajectory library is one point repeated (the receding default is now N = 40 too).
defaults:
  - override /library: single
  - override /targets: jumps
  - override /evaluate: divergence

name: divergence_paper
# Half the extras are refined: started where the library so far fails on training episodes
# drawn like these (rhddp.refine; docs/results.md, divergence vs. library size).
library:
  refine_fraction: 0.5
receding:
  horizon: 40
  steps: 150
targets:
  distance: [3.0, 6.0]
  jump_steps: [150, 250]
  jump_angle: 1.0
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null

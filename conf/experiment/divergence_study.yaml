# @package _global_
# The divergence study (paper §4) as pipeline runs, four sweeps of this preset:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study
# and its checks sweep=divergence_study_substeps, _raw and _weights (docs/pipeline.md, "The
# divergence study"). One run per link count, library seed, base trajectory, library size,
# limit setting and controller metric, each a normal run directory with its episodes table
# and a recording of its first diverged, missed and reached episodes; analysis/divergence.py
# draws the figure and its tables from them.
# Libraries grow along library.grow, half of each size step refined where the smaller library
# failed on training episodes; through the trajectory store (runtime.store) every library of
# a link count and seed reuses the trajectories and refinement steps of the smaller ones.
defaults:
  - override /library: single
  - override /targets: jumps
  - override /evaluate: divergence
  - override /limits: none

name: divergence_study
outputs: [episodes]
library:
  refine_fraction: 0.5
  grow: [6, 11, 21, 41]
receding:
  horizon: 40
  steps: 150
  # each library seed's base trajectory from its own cold-start noise (the rest starts and
  # refined trajectories already draw theirs from library.seed)
  seed: ${library.seed}
targets:
  distance: [3.0, 6.0]
  jump_steps: [150, 250]
  jump_angle: 1.0
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null
  # the same episodes for every library seed (seed=... would move them)
  seed: 0
  blow_up_factor: 1000
  record: outcomes

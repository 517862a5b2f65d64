# @package _global_
# A seconds-long run for tests and smoke checks:
#   python -m experiments.run experiment=tiny
defaults:
  - override /library: small
  - override /targets: jumps
  - override /evaluate: default

name: tiny
swimmer:
  n_links: 3
receding:
  horizon: 40       # shorter horizons (N <= ~30) make standing still the optimum: no swimming
  steps: 10
  warm_iterations: 5
  plan_steps: [2]
solver:
  max_iterations: 20
library:
  size: 2
targets:
  jump_steps: [10]
evaluate:
  episodes: 2
  steps: 20
  record_episodes: 2
  trail_steps: 10

# @package _global_
# Fig. 1: a long 3-link receding-horizon run (swims 5 m to its target, brakes, stops), the
# finite-horizon plans kept at three moments (tables/plans.parquet):
#   python -m experiments.run experiment=fig1
defaults:
  - override /receding: long
  - override /library: single
  - override /targets: fixed

name: fig1
swimmer:
  n_links: 3
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null
  episodes: 1
  steps: 200
  record_episodes: 1

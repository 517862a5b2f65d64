# @package _global_
# Time to target and final error vs. link count: the base receding-horizon trajectory
# (straight swimmer at rest, target 5 m ahead, N = 40) and the single-trajectory library
# controller on the same task:
#   python -m experiments.run experiment=links swimmer.n_links=5
# All link counts: sweep=links.
defaults:
  - override /library: single
  - override /targets: fixed

name: links
receding:
  horizon: 40
  steps: 300
targets:
  distance: [5.0, 5.0]
  angle: 0.0
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null
  episodes: 1
  steps: 400
  record_episodes: 1

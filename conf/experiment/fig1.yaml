# @package _global_
# Fig. 1: a long 3-link receding-horizon run (limit cycle), plans kept at three moments:
#   python -m experiments.run experiment=fig1
defaults:
  - override /receding: long
  - override /library: single
  - override /targets: fixed

name: fig1
swimmer:
  n_links: 3
targets:
  distance: [30.0, 30.0]
evaluate:
  episodes: 1
  steps: 100
  record_episodes: 1

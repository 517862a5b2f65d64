# @package _global_
# Fig. 2a: a 5-link swimmer swims to a target 5 m away, turns, brakes and stops on it:
#   python -m experiments.run experiment=fig2
defaults:
  - override /library: small
  - override /targets: fixed

name: fig2
swimmer:
  n_links: 5
receding:
  horizon: 40
  steps: 200
targets:
  distance: [5.0, 5.0]
  angle: 3.141592653589793
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null
  episodes: 8
  steps: 300
  record_episodes: 8

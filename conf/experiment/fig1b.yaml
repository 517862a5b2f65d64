# @package _global_
# Fig. 1b: receding-horizon trajectories of a 3-link swimmer converging to the steady
# swimming limit cycle. Besides the base trajectory (target 5 m ahead), the extra ones swim
# towards far targets (15-25 m, any direction), in the linear regime of the reward:
#   python -m experiments.run experiment=fig1b
defaults:
  - override /receding: long
  - override /library: small
  - override /targets: fixed

name: fig1b
swimmer:
  n_links: 3
receding:
  steps: 300
  plan_steps: []
library:
  size: 4
  distance: [15.0, 25.0]
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null
  episodes: 1
  steps: 50
  record_episodes: 1

# @package _global_
# Online receding-horizon DDP on the divergence study's episodes (docs/pipeline.md):
#   python -m experiments.run experiment=divergence_online swimmer.n_links=10
#   python -m experiments.run -m experiment=divergence_online sweep=divergence_online
# The ceiling a library's reach is compared with. The episodes, the receding settings and the
# limits are experiment=divergence_study's (a test checks that they agree), so its runs compare
# with the study's episode by episode; no library is built. About 30 times slower than a
# library's episodes: each run takes online.count of the 256 episodes from online.first, and
# sweep=divergence_online covers them in chunks.
defaults:
  - override /targets: jumps
  - override /evaluate: divergence
  - override /limits: none

name: divergence_online
outputs: [episodes]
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
  seed: 0
  blow_up_factor: 1000
  record: outcomes
online:
  first: 0
  count: 32

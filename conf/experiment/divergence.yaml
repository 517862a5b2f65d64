# @package _global_
# The paper's divergence result (§3.4): surprise target jumps, many episodes, a
# single-trajectory library (run it with library=paper for 20 more trajectories, and with
# evaluate=limited for angular-velocity limits):
#   python -m experiments.run experiment=divergence
#   python -m experiments.run experiment=divergence library=paper evaluate.limits.angular_velocity=2.0
# The whole study is the sweep sweep=divergence.
defaults:
  - override /library: single
  - override /targets: jumps
  - override /evaluate: divergence

name: divergence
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

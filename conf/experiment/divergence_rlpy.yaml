# @package _global_
# The divergence study with the RLPy/GRL ports' equations and RLPy's reward (the variant
# section; docs/design.md "A studied variant"): does the paper's divergence follow from them?
#   python -m experiments.run -m experiment=divergence_rlpy sweep=divergence_rlpy
# and its integrator check sweep=divergence_rlpy_substeps; the same with
# variant.equations=exact and/or variant.reward_form=paper (and name=divergence_rlpy-<key>)
# for its twins. analysis/divergence_rlpy.py draws them side by side; python -m analysis.all
# runs all four (docs/pipeline.md, "The divergence study"). The libraries are the study's
# rest starts without refinement (nested: one size's library inside the next).
defaults:
  - override /library: single
  - override /targets: jumps
  - override /evaluate: divergence
  - override /limits: none

name: divergence_rlpy
outputs: [episodes]
variant:
  equations: rlpy
  reward_form: rlpy
receding:
  horizon: 40
  steps: 150
  seed: ${library.seed}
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
  metric: wrapped

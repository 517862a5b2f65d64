# @package _global_
# Seconds per warm receding-horizon step of one swimmer (MPCController, internal coordinates,
# the base task; the speed figure), after an untimed pass; the basic launcher only:
#   python -m experiments.solver_runs -m experiment=receding_speed sweep=receding_speed
name: receding_speed
measure:
  table: receding_speed
  horizon: 40
  steps: 6
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null

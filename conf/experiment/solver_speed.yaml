# @package _global_
# Seconds per DDP iteration from scratch (the speed figure, analysis/speed.py), one problem,
# after an untimed warm-up; run its sweep on the basic launcher (one run at a time):
#   python -m experiments.solver_runs -m experiment=solver_speed sweep=solver_speed
name: solver_speed
measure:
  table: solver_speed
  problems: 1
  iterations: 3
  horizon: 40
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null

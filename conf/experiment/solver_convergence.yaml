# @package _global_
# DDP from scratch, iteration by iteration (the convergence figure, analysis/convergence.py):
#   python -m experiments.solver_runs -m experiment=solver_convergence sweep=solver_convergence
# One run: one link count and one Q-model (solver=derivatives|collocation), measure.problems
# problems solved together; experiments/solver_runs.py, docs/pipeline.md "Solver runs".
name: solver_convergence
measure:
  table: ddp_convergence
  problems: 2
  iterations: 100
  horizon: 40
evaluate:
  # the gains as stored, as when these runs were made (the default caps them: docs/pipeline.md)
  gain_cap: null

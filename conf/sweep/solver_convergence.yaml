# @package _global_
#   python -m experiments.solver_runs -m experiment=solver_convergence sweep=solver_convergence
# The convergence figure's runs: 3 link counts x 2 Q-models (with experiment=solver_convergence)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      solver: derivatives,collocation

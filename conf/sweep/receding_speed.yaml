# @package _global_
#   python -m experiments.solver_runs -m experiment=receding_speed sweep=receding_speed
# The speed figure's receding-step runs: 3 to 10 links, collocation (with
# experiment=receding_speed; the basic launcher)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,4,5,6,7,8,9,10

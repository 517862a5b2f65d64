# @package _global_
#   python -m experiments.solver_runs -m experiment=solver_speed sweep=solver_speed
# The speed figure's solver runs: 3 to 10 links x 2 Q-models (with experiment=solver_speed;
# the basic launcher, so that no two timed runs share the cores)
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,4,5,6,7,8,9,10
      solver: derivatives,collocation

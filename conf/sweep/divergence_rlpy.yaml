# @package _global_
# The RLPy/GRL variant's grid: 2 link counts x 2 bases x 3 sizes x 3 limit settings, library
# seed 0, the wrapped metric (36 runs of 256 episodes):
#   python -m experiments.run -m experiment=divergence_rlpy sweep=divergence_rlpy
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none,angular_velocity,torque
      swimmer.n_links: 3,5
      library.base: ahead,behind
      library.size: 1,6,21
      library.seed: 0

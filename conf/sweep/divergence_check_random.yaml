# @package _global_
# A check of the divergence study (docs/studies/divergence.md, refine_check): the study's
# 21-trajectory libraries grown the study's way, but each step's refined trajectories started
# at uniformly drawn training episodes instead of the worst (library.refine_pick=random), base
# ahead, no limits (6 runs):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_random
name: divergence_check_random
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      swimmer.n_links: 5,10
      library.base: ahead
      library.seed: 0,1,2
      library.size: 21
      library.refine_pick: random

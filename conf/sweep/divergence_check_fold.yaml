# @package _global_
# A check of the divergence study (docs/studies/divergence.md, fold_check), 120 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_fold
# The study's 10-link libraries of seed 0 (every base and size, read from the trajectory store)
# with the folded policy's fold started at 0.5 or 0.75 of a half turn, folded back to 0 at half
# a turn or clipped there (evaluate.fold_from, evaluate.fold), without limits and under the
# angular-velocity limit (the study's own runs are the wrapped policy and the default fold).
name: divergence_check_fold
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none,angular_velocity
      evaluate.fold: fold,clip
      evaluate.fold_from: 0.5,0.75
      swimmer.n_links: 10
      library.base: ahead,aside,behind
      library.size: 1,6,11,21,41
      library.seed: 0

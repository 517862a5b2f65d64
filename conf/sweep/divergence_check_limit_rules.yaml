# @package _global_
# A check of the divergence study (docs/studies/divergence.md, limit_rules), 12 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_limit_rules
# 10-link rest-start libraries of seed 0 (the base ahead and the first size - 1 of the study's
# rest starts, no refinement) under the angular-velocity limit with the wrapped policy, the
# limit applied by each rule of rhddp.swimmer.limit_rules (evaluate.limit_rule).
name: divergence_check_limit_rules
evaluate:
  metric: wrapped
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: angular_velocity
      evaluate.limit_rule: zero,scaled,lookahead
      swimmer.n_links: 10
      library.base: ahead
      library.seed: 0
      library.size: 1,6,21,41
      library.refine_fraction: 0
      library.grow: "[]"

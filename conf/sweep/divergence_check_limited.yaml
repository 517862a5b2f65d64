# @package _global_
# A check of the divergence study (docs/studies/divergence.md, limited_library), 24 runs:
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_check_limited
# 21-trajectory 10-link libraries of the base ahead and the study's first 20 rest starts (no
# refinement), their trajectories swum without limits (the study's, from the trajectory store)
# or under the angular-velocity limit (library.limits.angular_velocity=2: the planner
# unchanged, the plant given the limited control), evaluated without limits and under the
# limit, with the folded and the wrapped policy.
name: divergence_check_limited
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      library.limits.angular_velocity: null,2.0
      limits: none,angular_velocity
      evaluate.metric: folded,wrapped
      swimmer.n_links: 10
      library.base: ahead
      library.seed: 0,1,2
      library.size: 21
      library.refine_fraction: 0
      library.grow: "[]"

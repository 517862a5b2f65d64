# @package _global_
# The divergence study's integrator check: every library without limits in both of the
# study's metrics, its episodes with the plant in 5 RK4 substeps (the library stays the one
# built with 1); a divergence that disappears there is the integrator's, one that stays is
# the controller's (270 runs; the raw metric's: sweep=divergence_study_raw):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study_substeps
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none
      evaluate.metric: folded,wrapped
      evaluate.substeps: 5
      swimmer.n_links: 3,5,10
      library.base: ahead,aside,behind
      library.size: 1,6,11,21,41
      library.seed: 0,1,2

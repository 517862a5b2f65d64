# @package _global_
# The divergence study's main grid: 3 x 3 x 3 x 5 libraries, each under three limit settings
# with two controller metrics (810 runs of 256 episodes):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study
# Its checks: sweep=divergence_study_substeps (integrator), _raw (metric), _weights.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      library.seed: 0,1,2
      library.base: ahead,aside,behind
      library.size: 1,6,11,21,41
      limits: none,angular_velocity,torque
      evaluate.metric: folded,wrapped

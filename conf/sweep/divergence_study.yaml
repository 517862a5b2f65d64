# @package _global_
# The divergence study's main grid: 3 x 3 x 3 x 5 libraries, each under three limit settings
# with two controller metrics (810 runs of 256 episodes):
#   python -m experiments.run -m experiment=divergence_study sweep=divergence_study
# Its checks: sweep=divergence_study_substeps (integrator), _raw (metric), _weights.
# The library seed varies fastest: jobs side by side (hydra/launcher=joblib) build libraries
# that share no trajectory, and the first 135 jobs (no limits, folded) build every library;
# the others read them from the trajectory store.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: none,angular_velocity,torque
      evaluate.metric: folded,wrapped
      swimmer.n_links: 3,5,10
      library.base: ahead,aside,behind
      library.size: 1,6,11,21,41
      library.seed: 0,1,2

# The pipeline's primary config: `python -m experiments.run` (the main job),
# `python -m experiments.build_library`, `python -m experiments.evaluate`.
# Schema: experiments/config.py (RunConfig). docs/pipeline.md describes every group and says
# where each default lives (the library's settings dataclasses for the swimmer, the solver,
# the receding horizon, the reward, the limits and the divergence bounds).
defaults:
  - run_schema
  - _self_
  - swimmer: default
  - solver: collocation
  - receding: default
  - library: small
  - targets: jumps
  - evaluate: default
  # limits=none|angular_velocity|torque sets evaluate.limits (conf/limits/; none chosen here)
  - limits: null
  - experiment: null
  - sweep: null

name: main
seed: 0
out_dir: outputs

# reward.cx, reward.cu: the weights of eq. (8), defaults rhddp.swimmer.params.RewardWeights

runtime:
  threads: 1
  progress: null
  record: true
  wait_for_lock: false  # true: wait for another invocation of the same run instead of refusing
  # the trajectory store (experiments/store.py): every library trajectory, computed once and
  # reused by any run (null: none); the environment's RHDDP_STORE, if set, moves it
  store: ${oc.env:RHDDP_STORE,${out_dir}/store}

hydra:
  job:
    chdir: false
    env_set:
      OMP_WAIT_POLICY: ${oc.env:OMP_WAIT_POLICY,PASSIVE}
    config:
      override_dirname:
        # what names a run directory; these keys name the experiment or change no result
        exclude_keys: [name, out_dir, experiment, sweep, runtime.threads, runtime.progress,
                       runtime.record, runtime.wait_for_lock, runtime.store]
  # Deterministic run directories (run key = overrides + config hash): a restarted sweep
  # finds its finished runs, and a single run with the same config as a sweep job reuses it.
  run:
    dir: ${out_dir}/${hydra.job.name}/${name}/${rhddp_run_key:${hydra.job.override_dirname}}
  sweep:
    dir: ${out_dir}/${hydra.job.name}/${name}
    subdir: ${rhddp_run_key:${hydra.job.override_dirname}}
  callbacks:
    pipeline:
      _target_: experiments.callbacks.PipelineCallback

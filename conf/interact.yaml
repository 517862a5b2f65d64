# Real-time interaction (issue 7): drag the target, the swimmer follows.
#   python -m experiments.interact                                   # 3 links, library built on start
#   python -m experiments.interact swimmer.n_links=5 library.file=path/to/library.npz
#   python -m experiments.interact controller=mpc limits.enabled=true record=session.rrd
# Schema: experiments/interact/config.py (InteractConfig). docs/interact.md describes every key.
defaults:
  - interact_schema
  - _self_
  - swimmer: default

controller: library      # library | mpc (the m key switches)
speed: 1.0               # speed-up factor at the start (+ / - keys): 0.25 0.5 1 2 4 8
start_distance: 5.0      # first target: this far straight ahead of the nose (m)
record: null             # e.g. session.rrd (relative: in the run directory)
max_frames: null         # close after this many frames
status_file: null        # JSON summary of the last frame (scripting, tests)
save_figure: null        # save the canvas on exit (e.g. last.png)
threads: 1
out_dir: outputs

# reward (cx, cu) and bounds: the library's defaults (rhddp/swimmer/params.py RewardWeights,
# DivergenceBounds); override e.g. reward.cu=0.1 or bounds.max_torque=50

library:
  file: null             # a library .npz; null: build one on start (kept in the cache)
  size: 1                # trajectories (the base one + size-1 seeded others)
  steps: 200             # receding steps per trajectory (10 s at dt = 0.05)
  horizon: 40
  warm_iterations: 2
  seed: 0
  distance: [2.0, 8.0]
  branch_fraction: 0.0   # of the size-1 others, this share start on the rest ones, swimming
  cache: true            # <out_dir>/interact/cache/library_d<links>_<hash>.npz

mpc:
  horizon: 40
  first_iterations: 30
  warm_iterations: 1
  q_model: collocation

limits:
  enabled: false
  angular_velocity: 2.0  # rad/s, on the joints' relative angular velocities

view:
  backend: TkAgg         # Agg: headless (needs max_frames)
  width: 8.0
  height: 6.0
  dpi: 100.0
  half_width: 8.0        # m of world either side of the centre
  trail: 200
  target_radius: 0.3

hydra:
  job:
    name: interact     # not __main__ (the entry point is experiments/interact/__main__.py)
    chdir: false
    env_set:
      OMP_WAIT_POLICY: ${oc.env:OMP_WAIT_POLICY,PASSIVE}
  run:
    dir: ${out_dir}/interact/${now:%Y-%m-%d_%H-%M-%S}
  callbacks:
    interact:  # validates the config and library.file before the run directory exists
      _target_: experiments.interact.app.InteractCallback

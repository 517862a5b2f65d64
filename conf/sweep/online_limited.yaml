# @package _global_
# Online receding-horizon DDP on all 256 of the divergence study's episodes under the
# angular-velocity limit (2 rad/s), in chunks of 32, at 5 and 10 links (16 runs; at 10 links
# each ~15 min on one core at ~2.7e6 RK4 steps/s): the ceiling under the limit that issue 31 compares the grown
# libraries' reach under the limit with (docs/studies/library_growth.md):
#   python -m experiments.run -m experiment=divergence_online sweep=online_limited
# Its own name, so that analysis.studies.divergence.online_ceiling (no limits) never pools it.
name: online_limited
online:
  count: 32
evaluate:
  episodes: 256
outputs: [episodes]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      limits: angular_velocity
      swimmer.n_links: 10,5
      online.first: 0,32,64,96,128,160,192,224
      online.count: 32

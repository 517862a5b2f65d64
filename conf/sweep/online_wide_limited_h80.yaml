# @package _global_
# Online receding-horizon DDP at a horizon of 80 steps (4 s) under the angular-velocity limit
# (2 rad/s) on the second schedule's episodes (sweep=library_growth_wide's), all 256 in chunks
# of 32 at 10 links (8 runs):
#   python -m experiments.run -m experiment=divergence_online sweep=online_wide_limited_h80
# Each chunk took about an hour, two side by side on 2 cores (10-link torch step ~0.85e6 RK4
# steps/s on one thread there, docs/studies/library_growth.md); finished chunks are skipped.
# The ceiling under the limit that the default's libraries under the limit
# (sweep=library_growth_limited_cap5_h80 +evaluate/targets=wide) are measured against
# (docs/studies/library_growth.md, "the gap under the limit"). Its own name, so that the
# horizon-40 online rows (sweep=online_wide) never pool it.
defaults:
  - /evaluate/targets: wide

name: online_wide_limited_h80
receding:
  horizon: 80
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
      swimmer.n_links: 10
      online.first: 0,32,64,96,128,160,192,224
      online.count: 32

# @package _global_
# Online receding-horizon DDP at a horizon of 80 steps (4 s) on sweep=library_growth_wide's
# episodes (the second schedule), all 256 in chunks of 32 at 10 links (8 runs, each ~10 min
# on one core): the online counterpart of sweep=library_growth_limited_cap5_h80, to compare a
# library solved at horizon 80 with online RH-DDP at the same horizon
# (docs/studies/library_growth.md, "far targets, and the horizon"):
#   python -m experiments.run -m experiment=divergence_online sweep=online_wide_h80
# Its own name, so that the horizon-40 online rows (sweep=online_wide) never pool it.
defaults:
  - /evaluate/targets: wide

name: online_wide_h80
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
      swimmer.n_links: 10
      online.first: 0,32,64,96,128,160,192,224
      online.count: 32

# @package _global_
# Online receding-horizon DDP on sweep=library_growth_wide's episodes (the second schedule,
# evaluate.targets there), all 256 in chunks of 32, at 5 and 10 links (16 runs; at 10 links
# each ~5 min on one core):
#   python -m experiments.run -m experiment=divergence_online sweep=online_wide
defaults:
  - /evaluate/targets: wide

name: online_wide
online:
  count: 32
evaluate:
  episodes: 256
outputs: [episodes]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 5,10
      online.first: 0,32,64,96,128,160,192,224
      online.count: 32

# @package _global_
# Online receding-horizon DDP on all 256 of the divergence study's episodes, in chunks of 32
# (online.first), at 3, 5 and 10 links (24 runs; at 10 links each takes ~10 min on one core):
#   python -m experiments.run -m experiment=divergence_online sweep=divergence_online
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      online.first: 0,32,64,96,128,160,192,224

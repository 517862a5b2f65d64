# @package _global_
# Online receding-horizon DDP on all 256 of the divergence study's episodes, 24 runs:
#   python -m experiments.run -m experiment=divergence_online sweep=divergence_online
# Chunks of 32 (online.first) at 3, 5 and 10 links; at 10 links each takes ~5 min on one
# core. The section, the 256 episodes and the outputs are set here too, so that the sweep composes with any
# experiment; the jobs name the runs analysis.studies.divergence.online_ceiling makes.
online:
  count: 32
evaluate:
  episodes: 256
outputs: [episodes]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      online.first: 0,32,64,96,128,160,192,224
      online.count: 32

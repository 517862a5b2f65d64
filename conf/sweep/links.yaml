# @package _global_
# Every link count of the paper (3-10) on the links preset (8 runs):
#   python -m experiments.run experiment=links sweep=links
name: links
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,4,5,6,7,8,9,10

# @package _global_
# The libraries of the divergence study: 3, 5 and 10 links x library sizes 1-41 (18 builds);
# each is then evaluated with and without angular-velocity limits (experiments.evaluate):
#   python -m experiments.build_library experiment=divergence_paper sweep=divergence_paper
name: divergence_paper
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      swimmer.n_links: 3,5,10
      library.size: 1,2,6,11,21,41

# The paper's divergence remedy: the base trajectory and 20 additional ones.
size: 21
seed: ${seed}

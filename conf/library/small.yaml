# The main job's library: the base trajectory and 5 seeded extra ones.
size: 6
seed: ${seed}

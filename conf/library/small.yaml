# The main job's library: the base trajectory and 3 seeded extra ones.
size: 4
seed: ${seed}
distance: [2.0, 8.0]

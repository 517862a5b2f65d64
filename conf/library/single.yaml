# A single-trajectory library: the base run only (straight swimmer, target 5 m ahead).
size: 1
seed: ${seed}

# Receding-horizon DDP (paper §2.3): horizon N, T receding steps per library trajectory.
horizon: 40
steps: 150
warm_iterations: 10
init_noise: 1.0e-2
seed: 0
plan_steps: []

# Long receding-horizon runs (Fig. 1: the limit cycle; plans kept at three moments).
horizon: 40
steps: 400
warm_iterations: 10
init_noise: 1.0e-2
seed: 0
plan_steps: [50, 150, 300]

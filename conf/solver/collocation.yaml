# DDP with the collocation Q-model (paper §2.2.2): the receding-horizon default.
q_model: collocation
max_iterations: 100
collocation_scale: 1.0e-3
collocation_pattern: minimal
mu_init: 0.0
mu_min: 1.0e-6
mu_max: 1.0e10
line_search_steps: 11
alpha_min: 1.0e-3
accept_ratio: 0.1
# warm re-solves stop after 1-2 sweeps (rhddp.receding.default_ddp)
tol_expected: 1.0e-8
tol_control: 1.0e-4

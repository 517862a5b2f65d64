# DDP with the derivative Q-model (eq. 4), Gauss-Newton (iLQR); second_order: true for full DDP.
q_model: derivatives
max_iterations: 100
second_order: false
mu_init: 0.0
mu_min: 1.0e-6
mu_max: 1.0e10
line_search_steps: 11
alpha_min: 1.0e-3
accept_ratio: 0.1
tol_expected: 1.0e-8
tol_control: 1.0e-4

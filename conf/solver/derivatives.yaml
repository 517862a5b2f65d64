# DDP with the derivative Q-model (eq. 4), Gauss-Newton (iLQR); second_order: true for full DDP.
# The other values are the schema's defaults: rhddp.receding.default_ddp() (rhddp/settings.py),
# then rhddp.ddp.DDPSettings (rhddp/ddp/settings.py).
q_model: derivatives

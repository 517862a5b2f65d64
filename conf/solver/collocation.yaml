# DDP with the collocation Q-model (paper §2.2.2): the receding-horizon default. Every value
# is the schema's default: rhddp.receding.default_ddp() (rhddp/settings.py), the fields it
# does not set rhddp.ddp.DDPSettings (rhddp/ddp/settings.py).

# Receding-horizon DDP (paper §2.3): horizon N, T receding steps per library trajectory.
# The other values are the schema's defaults: rhddp.receding.RecedingSettings
# (rhddp/settings.py).
steps: 150

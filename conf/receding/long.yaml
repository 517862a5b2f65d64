# Long receding-horizon runs (Fig. 1: the limit cycle; plans kept at three moments).
# The other values: rhddp.receding.RecedingSettings (rhddp/settings.py).
steps: 400
plan_steps: [50, 150, 300]

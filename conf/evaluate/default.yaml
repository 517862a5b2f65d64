# Closed-loop episodes of the nearest-neighbour controller, no limits. The other values are
# the schema's defaults: experiments.config.EvaluateConfig, its limits rhddp.controller.Limits
# (rhddp/settings.py) and its bounds rhddp.swimmer.params.DivergenceBounds.
seed: ${seed}

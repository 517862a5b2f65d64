# Many episodes for divergence fractions (>= 200 per configuration); few recorded.
defaults:
  - default
  - _self_
episodes: 256
steps: 400
record_episodes: 4

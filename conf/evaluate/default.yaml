# Closed-loop episodes of the nearest-neighbour controller, no limits.
episodes: 16
steps: 300
seed: ${seed}
limits:
  torque: null
  angular_velocity: null
bounds:
  max_torque: 100.0
  max_angular_velocity: 30.0
  max_energy: 1000.0
reach_radius: 0.3
record_episodes: 8
trail_steps: 100
library_file: null

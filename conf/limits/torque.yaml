# @package evaluate.limits
# Torques hard-limited to 10 N m (the paper's "hard-limiting the torque").
torque: 10.0
angular_velocity: null

# @package evaluate.limits
# The paper's footnote remedy: joint angular velocities limited to 2 rad/s.
torque: null
angular_velocity: 2.0

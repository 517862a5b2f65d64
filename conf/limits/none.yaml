# @package evaluate.limits
# No limits on the executed torques (the divergence study's first limit setting):
#   python -m experiments.run limits=none
torque: null
angular_velocity: null

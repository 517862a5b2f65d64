# The divergence study's own episodes (conf/experiment/divergence_study.yaml's targets) as
# evaluate.targets, for libraries refined on another schedule (targets):
#   python -m experiments.run ... +evaluate/targets=study
# First target 3-6 m away in any direction, jumps at steps 150 and 250 to 2-5 m from the
# nose within 1 rad of straight behind.
kind: jumps
distance: [3.0, 6.0]
angle: 3.141592653589793
jump_steps: [150, 250]
jump_radius: [2.0, 5.0]
jump_angle: 1.0

# The second schedule of issue 31 (docs/studies/library_growth.md), the episodes only
# (evaluate.targets; `targets` stays the schedule the library is refined on):
#   python -m experiments.run ... +evaluate/targets=wide
# First target 2-8 m away in any direction, jumps at steps 100 and 220 to 1.5-6 m from the
# nose in any direction.
kind: jumps
distance: [2.0, 8.0]
angle: 3.141592653589793
jump_steps: [100, 220]
jump_radius: [1.5, 6.0]
jump_angle: 3.141592653589793

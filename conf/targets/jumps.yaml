# Surprise jumps: first target 3-6 m away in any direction, then at step 150 it jumps
# 2-5 m from the nose, anywhere within 90 degrees of straight behind.
kind: jumps
distance: [3.0, 6.0]
angle: 3.141592653589793
jump_steps: [150]
jump_radius: [2.0, 5.0]
jump_angle: 1.5707963267948966

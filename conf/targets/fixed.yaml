# A fixed target 5 m straight ahead (swim, brake and stop on it).
kind: fixed
distance: [5.0, 5.0]
angle: 0.0

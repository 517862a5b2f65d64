# A target moving on a circle of 3 m radius at 0.1 m/s, starting 5 m ahead.
kind: moving
distance: [5.0, 5.0]
angle: 0.0
radius: 3.0
speed: 0.1

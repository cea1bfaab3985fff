# case1: 0.6 m fiber: wind the open arc into a U (half a turn of a coil)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case1
description: '0.6 m fiber: wind the open arc into a U (half a turn of a coil)'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 2.5, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04968, 0.00503]
- [0.09714, 0.02052]
- [0.13974, 0.04653]
- [0.17453, 0.08229]
- [0.19857, 0.126]
- [0.2095, 0.17465]
- [0.20606, 0.2244]
- [0.18838, 0.27103]
- [0.158, 0.31057]
- [0.1176, 0.33982]
- [0.07064, 0.35663]
- [0.02088, 0.36003]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name case1 --fiber fiber_0p6 --curvature 2.5 --path ''0.02
  0.36 3.1416'' --description ''0.6 m fiber: wind the open arc into a U (half a turn
  of a coil)'' --json'

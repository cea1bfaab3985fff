# case1: 0.6 m fiber: wind the open arc into a U (half a turn of a coil)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case1
description: '0.6 m fiber: wind the open arc into a U (half a turn of a coil)'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04968, 0.00504]
- [0.09714, 0.02054]
- [0.13973, 0.04654]
- [0.17453, 0.0823]
- [0.1986, 0.12599]
- [0.20957, 0.17464]
- [0.20615, 0.22439]
- [0.18844, 0.271]
- [0.15801, 0.3105]
- [0.11758, 0.33971]
- [0.07064, 0.35657]
- [0.02088, 0.36019]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name case1 --fiber fiber_0p6 --curvature 3.2 --path ''0.02
  0.36 3.1416'' --description ''0.6 m fiber: wind the open arc into a U (half a turn
  of a coil)'' --json'

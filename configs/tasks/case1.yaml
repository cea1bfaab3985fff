# case1: 0.6 m fiber: wind the initial arc into a U (half a turn of a coil)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case1
description: '0.6 m fiber: wind the initial arc into a U (half a turn of a coil)'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04969, 0.00495]
- [0.09719, 0.0203]
- [0.13985, 0.04621]
- [0.17463, 0.08198]
- [0.19859, 0.12573]
- [0.20939, 0.17442]
- [0.20581, 0.22415]
- [0.18809, 0.27076]
- [0.15777, 0.31036]
- [0.1175, 0.33978]
- [0.07062, 0.35683]
- [0.02086, 0.36032]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name case1 --fiber fiber_0p6 --path ''0.02 0.36 3.1416''
  --description ''0.6 m fiber: wind the initial arc into a U (half a turn of a coil)''
  --json'

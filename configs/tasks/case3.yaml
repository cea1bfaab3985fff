# case3: 0.6 m fiber: tighter winding through an intermediate pose
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case3
description: '0.6 m fiber: tighter winding through an intermediate pose'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, -0.0]
- [0.04995, -0.00214]
- [0.09992, -0.0036]
- [0.14951, 0.00219]
- [0.19566, 0.021]
- [0.2315, 0.05547]
- [0.24884, 0.102]
- [0.2437, 0.15142]
- [0.21915, 0.19473]
- [0.18219, 0.22825]
- [0.1392, 0.25373]
- [0.0944, 0.27592]
- [0.05085, 0.30045]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.25, y_m: 0.42, yaw_rad: 1.2}
- {x_m: 0.05, y_m: 0.3, yaw_rad: 2.6}
made_by: 'coiler make-task --name case3 --fiber fiber_0p6 --path ''0.25 0.42 1.2;
  0.05 0.30 2.6'' --description ''0.6 m fiber: tighter winding through an intermediate
  pose'' --json'

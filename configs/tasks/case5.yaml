# case5: 1.0 m fiber: J/S bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case5
description: '1.0 m fiber: J/S bend'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, 0.0]
- [0.08065, -0.01911]
- [0.15252, -0.06113]
- [0.22264, -0.10613]
- [0.30031, -0.13555]
- [0.3828, -0.13044]
- [0.45006, -0.08274]
- [0.48237, -0.00666]
- [0.48034, 0.07636]
- [0.45917, 0.15691]
- [0.43608, 0.23697]
- [0.42761, 0.31967]
- [0.44888, 0.39971]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.45, y_m: 0.4, yaw_rad: 1.2}
made_by: 'coiler make-task --name case5 --fiber fiber_1p0 --path ''0.45 0.40 1.2''
  --description ''1.0 m fiber: J/S bend'' --json'

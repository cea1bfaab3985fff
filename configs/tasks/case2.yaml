# case2: 0.6 m fiber: S bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case2
description: '0.6 m fiber: S bend'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, -0.0]
- [0.04881, -0.00986]
- [0.09325, -0.03267]
- [0.136, -0.05859]
- [0.18198, -0.07798]
- [0.23162, -0.08088]
- [0.27717, -0.0612]
- [0.30868, -0.02277]
- [0.32439, 0.02456]
- [0.33155, 0.07404]
- [0.34087, 0.12313]
- [0.36218, 0.16815]
- [0.39963, 0.20076]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.4, y_m: 0.2, yaw_rad: 0.6}
made_by: 'coiler make-task --name case2 --fiber fiber_0p6 --curvature 3.2 --jitter
  0.25 --path ''0.40 0.20 0.6'' --description ''0.6 m fiber: S bend'' --json'

# case2: 0.6 m fiber: S bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case2
description: '0.6 m fiber: S bend'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, -0.0]
- [0.04881, -0.00983]
- [0.09328, -0.03259]
- [0.13606, -0.05846]
- [0.18204, -0.07786]
- [0.23167, -0.08089]
- [0.27732, -0.06144]
- [0.30904, -0.02319]
- [0.32495, 0.02408]
- [0.3322, 0.07354]
- [0.34144, 0.12265]
- [0.36249, 0.1678]
- [0.39964, 0.20077]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.4, y_m: 0.2, yaw_rad: 0.6}
made_by: 'coiler make-task --name case2 --fiber fiber_0p6 --curvature 3.2 --path ''0.40
  0.20 0.6'' --description ''0.6 m fiber: S bend'' --json'

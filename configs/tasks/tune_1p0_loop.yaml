# tune_1p0_loop: 1.0 m fiber (tuning task, not a test case): a loop
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: tune_1p0_loop
description: '1.0 m fiber (tuning task, not a test case): a loop'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 1.8, curvature_jitter_1_m: 0.15}
target_m:
- [0.0, 0.0]
- [0.08302, 0.00644]
- [0.1635, 0.02763]
- [0.23724, 0.06611]
- [0.29778, 0.12304]
- [0.3375, 0.19596]
- [0.34995, 0.27802]
- [0.33265, 0.35919]
- [0.28824, 0.42933]
- [0.22315, 0.48093]
- [0.14535, 0.51015]
- [0.06244, 0.51627]
- [-0.01917, 0.5003]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.25, y_m: 0.6, yaw_rad: 2.7}
- {x_m: -0.02, y_m: 0.5, yaw_rad: 3.4}
made_by: 'coiler make-task --name tune_1p0_loop --fiber fiber_1p0 --curvature 1.8
  --jitter 0.15 --path ''0.25 0.60 2.7; -0.02 0.50 3.4'' --description ''1.0 m fiber
  (tuning task, not a test case): a loop'' --json'

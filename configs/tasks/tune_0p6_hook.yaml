# tune_0p6_hook: 0.6 m fiber (tuning task, not a test case): a hook
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: tune_0p6_hook
description: '0.6 m fiber (tuning task, not a test case): a hook'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.0, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, -0.0]
- [0.04993, 0.0023]
- [0.09915, 0.0109]
- [0.14616, 0.02776]
- [0.18846, 0.05425]
- [0.22276, 0.09048]
- [0.24562, 0.13479]
- [0.25454, 0.18385]
- [0.24882, 0.23339]
- [0.22978, 0.27951]
- [0.20009, 0.31964]
- [0.16289, 0.35297]
- [0.12094, 0.38013]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.12, y_m: 0.38, yaw_rad: 2.6}
made_by: 'coiler make-task --name tune_0p6_hook --fiber fiber_0p6 --curvature 3.0
  --jitter 0.25 --path ''0.12 0.38 2.6'' --description ''0.6 m fiber (tuning task,
  not a test case): a hook'' --json'

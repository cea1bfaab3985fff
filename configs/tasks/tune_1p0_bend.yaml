# tune_1p0_bend: 1.0 m fiber (tuning task, not a test case): a wide bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: tune_1p0_bend
description: '1.0 m fiber (tuning task, not a test case): a wide bend'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 2.2, curvature_jitter_1_m: 0.15}
target_m:
- [0.0, -0.0]
- [0.08318, -0.00473]
- [0.16615, -0.01244]
- [0.24943, -0.01436]
- [0.33171, -0.00201]
- [0.40794, 0.03108]
- [0.46954, 0.08673]
- [0.50792, 0.16033]
- [0.51898, 0.24264]
- [0.50538, 0.32467]
- [0.47465, 0.40206]
- [0.43623, 0.476]
- [0.39982, 0.55094]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.4, y_m: 0.55, yaw_rad: 2.0}
made_by: 'coiler make-task --name tune_1p0_bend --fiber fiber_1p0 --curvature 2.2
  --jitter 0.15 --path ''0.40 0.55 2.0'' --description ''1.0 m fiber (tuning task,
  not a test case): a wide bend'' --json'

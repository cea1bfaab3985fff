# tune_dual_roll07: nominal 0.6 m fiber (two-arm tuning task, not a test case): tools rolled 0.7 rad in opposite senses
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: tune_dual_roll07
description: 'nominal 0.6 m fiber (two-arm tuning task, not a test case): tools rolled
  0.7 rad in opposite senses'
fiber: fiber_0p6
cell: dual
dimension: 3
initial:
  span_m: 0.4
  hold_height_m: 0.4
  span_center_m: [0.0, 0.3]
  position_jitter_m: 0.01
  orientation_jitter_rad: 0.05
target_m:
- [-0.14077, 0.31976, 0.41972]
- [-0.12235, 0.34661, 0.38195]
- [-0.10687, 0.36257, 0.33728]
- [-0.08964, 0.36589, 0.29059]
- [-0.06662, 0.35539, 0.24769]
- [-0.03603, 0.33179, 0.21639]
- [7.0e-05, 0.29973, 0.20476]
- [0.03618, 0.2677, 0.21639]
- [0.06678, 0.24414, 0.24771]
- [0.08978, 0.23376, 0.29065]
- [0.10695, 0.23725, 0.33735]
- [0.12235, 0.25336, 0.382]
- [0.14075, 0.28025, 0.41975]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.14, 0.32, 0.42]
    rotation_rad: [0.7, 0.0, 0.0]
  - position_m: [0.14, 0.28, 0.42]
    rotation_rad: [-0.7, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_0p6 --name tune_dual_roll07 --path
  ''-0.14 0.32 0.42 0.7 0 0 | 0.14 0.28 0.42 -0.7 0 0'' --description ''nominal 0.6
  m fiber (two-arm tuning task, not a test case): tools rolled 0.7 rad in opposite
  senses'' --time-limit 30
  --json'

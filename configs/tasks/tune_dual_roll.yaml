# tune_dual_roll: nominal 0.6 m fiber (two-arm tuning task, not a test case): tools rolled in opposite senses, one arm lower
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: tune_dual_roll
description: 'nominal 0.6 m fiber (two-arm tuning task, not a test case): tools rolled
  in opposite senses, one arm lower'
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
- [-0.13086, 0.29999, 0.4296]
- [-0.11415, 0.27938, 0.38738]
- [-0.10572, 0.26447, 0.34045]
- [-0.09758, 0.25672, 0.29178]
- [-0.08187, 0.25775, 0.24448]
- [-0.05289, 0.26878, 0.20565]
- [-0.0115, 0.28803, 0.18644]
- [0.03261, 0.30905, 0.19444]
- [0.06779, 0.32426, 0.22598]
- [0.08987, 0.33009, 0.27025]
- [0.10268, 0.32694, 0.31841]
- [0.11365, 0.31642, 0.36601]
- [0.13084, 0.3, 0.40988]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.13, 0.3, 0.43]
    rotation_rad: [-0.5, 0.0, 0.0]
  - position_m: [0.13, 0.3, 0.41]
    rotation_rad: [0.4, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_0p6 --name tune_dual_roll --path
  ''-0.13 0.30 0.43 -0.5 0 0 | 0.13 0.30 0.41 0.4 0 0'' --description ''nominal 0.6
  m fiber (two-arm tuning task, not a test case): tools rolled in opposite senses,
  one arm lower'' --json'

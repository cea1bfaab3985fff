# table1_a: skewed arc: arm 0 raised, arm 1 lowered, moved in and aside (3D)
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_a
description: 'skewed arc: arm 0 raised, arm 1 lowered, moved in and aside (3D)'
fiber: fiber_untrained_3d
cell: dual
dimension: 3
initial:
  span_m: 0.4
  hold_height_m: 0.4
  span_center_m: [0.0, 0.3]
  position_jitter_m: 0.01
  orientation_jitter_rad: 0.05
target_m:
- [-0.1209, 0.30004, 0.44955]
- [-0.10465, 0.30013, 0.40241]
- [-0.09897, 0.30019, 0.35276]
- [-0.0965, 0.29927, 0.30283]
- [-0.08959, 0.29623, 0.25345]
- [-0.07125, 0.28992, 0.20754]
- [-0.03761, 0.27993, 0.17236]
- [0.00805, 0.26765, 0.15738]
- [0.05529, 0.25601, 0.16713]
- [0.09406, 0.24749, 0.19712]
- [0.12149, 0.24269, 0.23852]
- [0.14134, 0.24077, 0.28435]
- [0.16034, 0.24051, 0.33059]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.12, 0.3, 0.45]
    rotation_rad: [0.0, 0.0, 0.0]
  - position_m: [0.16, 0.24, 0.33]
    rotation_rad: [0.0, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_a
  --path ''-0.12 0.30 0.45 0 0 0 | 0.16 0.24 0.33 0 0 0'' --description ''skewed arc:
  arm 0 raised, arm 1 lowered, moved in and aside (3D)'' --json'

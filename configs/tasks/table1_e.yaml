# table1_e: sideways U: both tools rolled 1 rad about the fiber axis, grippers brought in: the arc swings out of its plane
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_e
description: 'sideways U: both tools rolled 1 rad about the fiber axis, grippers brought
  in: the arc swings out of its plane'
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
- [-0.12103, 0.30003, 0.41977]
- [-0.10507, 0.33918, 0.39338]
- [-0.09954, 0.37933, 0.36413]
- [-0.09434, 0.41896, 0.33412]
- [-0.07935, 0.45663, 0.3051]
- [-0.04718, 0.4865, 0.28197]
- [-0.0001, 0.49838, 0.27277]
- [0.04697, 0.4865, 0.28201]
- [0.07912, 0.45662, 0.30516]
- [0.0941, 0.41894, 0.33418]
- [0.09928, 0.37931, 0.36419]
- [0.10481, 0.33915, 0.39343]
- [0.12076, 0.3, 0.41981]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.12, 0.3, 0.42]
    rotation_rad: [1.0, 0.0, 0.0]
  - position_m: [0.12, 0.3, 0.42]
    rotation_rad: [1.0, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_e
  --path ''-0.12 0.30 0.42 1.0 0 0 | 0.12 0.30 0.42 1.0 0 0'' --description ''sideways
  U: both tools rolled 1 rad about the fiber axis, grippers brought in: the arc swings
  out of its plane'' --json'

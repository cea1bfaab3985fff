# tune_dual_loop: nominal 0.6 m fiber (two-arm tuning task, not a test case): grippers brought together, offset in y, tools pitched
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: tune_dual_loop
description: 'nominal 0.6 m fiber (two-arm tuning task, not a test case): grippers
  brought together, offset in y, tools pitched'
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
- [-0.05089, 0.33981, 0.43017]
- [-0.01201, 0.34253, 0.39937]
- [0.01397, 0.35211, 0.35789]
- [0.02841, 0.35989, 0.31078]
- [0.03129, 0.35641, 0.26125]
- [0.02065, 0.3335, 0.21875]
- [-0.00143, 0.29314, 0.20147]
- [-0.02368, 0.25367, 0.22046]
- [-0.03436, 0.23325, 0.26417]
- [-0.03085, 0.23315, 0.31376]
- [-0.01529, 0.24439, 0.3598]
- [0.01173, 0.25675, 0.39985]
- [0.0509, 0.26022, 0.43021]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.09, 0.33, 0.44]
    rotation_rad: [0.0, -0.4, 0.0]
  - position_m: [0.09, 0.27, 0.44]
    rotation_rad: [0.0, 0.4, 0.0]
- arms:
  - position_m: [-0.05, 0.34, 0.43]
    rotation_rad: [0.0, -0.6, 0.0]
  - position_m: [0.05, 0.26, 0.43]
    rotation_rad: [0.0, 0.6, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_0p6 --name tune_dual_loop --path
  ''-0.09 0.33 0.44 0 -0.4 0 | 0.09 0.27 0.44 0 0.4 0; -0.05 0.34 0.43 0 -0.6 0 |
  0.05 0.26 0.43 0 0.6 0'' --description ''nominal 0.6 m fiber (two-arm tuning task,
  not a test case): grippers brought together, offset in y, tools pitched'' --json'

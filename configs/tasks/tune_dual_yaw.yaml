# tune_dual_yaw: nominal 0.6 m fiber (two-arm tuning task, not a test case): grippers offset in y and z, tools yawed
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: tune_dual_yaw
description: 'nominal 0.6 m fiber (two-arm tuning task, not a test case): grippers
  offset in y and z, tools yawed'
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
- [-0.13088, 0.27036, 0.41971]
- [-0.11509, 0.26612, 0.3726]
- [-0.10868, 0.26435, 0.32306]
- [-0.10323, 0.26563, 0.27339]
- [-0.09039, 0.27106, 0.22548]
- [-0.06352, 0.28176, 0.18503]
- [-0.02214, 0.29707, 0.16245]
- [0.02445, 0.31337, 0.16629]
- [0.06324, 0.32612, 0.19451]
- [0.0883, 0.33326, 0.23696]
- [0.10275, 0.33539, 0.28473]
- [0.11412, 0.33386, 0.33339]
- [0.13086, 0.32963, 0.38024]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.13, 0.27, 0.42]
    rotation_rad: [0.0, 0.0, -0.25]
  - position_m: [0.13, 0.33, 0.38]
    rotation_rad: [0.0, 0.0, -0.25]
made_by: 'coiler make-task --cell dual --fiber fiber_0p6 --name tune_dual_yaw --path
  ''-0.13 0.27 0.42 0 0 -0.25 | 0.13 0.33 0.38 0 0 -0.25'' --description ''nominal
  0.6 m fiber (two-arm tuning task, not a test case): grippers offset in y and z,
  tools yawed'' --json'

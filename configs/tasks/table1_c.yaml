# table1_c: out-of-plane loop: grippers brought together, offset in y, tools pitched 1 rad: a 3D coil turn
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_c
description: 'out-of-plane loop: grippers brought together, offset in y, tools pitched
  1 rad: a 3D coil turn'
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
- [-0.02094, 0.24002, 0.4499]
- [0.02632, 0.24027, 0.43503]
- [0.06042, 0.24258, 0.39904]
- [0.07514, 0.24948, 0.35209]
- [0.06867, 0.26344, 0.30487]
- [0.04263, 0.28522, 0.26871]
- [0.00353, 0.31205, 0.2544]
- [-0.03681, 0.33767, 0.26731]
- [-0.06552, 0.35581, 0.30339]
- [-0.07418, 0.36398, 0.35155]
- [-0.06038, 0.36415, 0.39924]
- [-0.02637, 0.36094, 0.43523]
- [0.02091, 0.35977, 0.45]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.1, 0.26, 0.45]
    rotation_rad: [0.0, -0.6, 0.0]
  - position_m: [0.1, 0.34, 0.45]
    rotation_rad: [0.0, 0.6, 0.0]
- arms:
  - position_m: [-0.02, 0.24, 0.45]
    rotation_rad: [0.0, -1.0, 0.0]
  - position_m: [0.02, 0.36, 0.45]
    rotation_rad: [0.0, 1.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_c
  --path ''-0.10 0.26 0.45 0 -0.6 0 | 0.10 0.34 0.45 0 0.6 0; -0.02 0.24 0.45 0 -1.0
  0 | 0.02 0.36 0.45 0 1.0 0'' --description ''out-of-plane loop: grippers brought
  together, offset in y, tools pitched 1 rad: a 3D coil turn'' --json'

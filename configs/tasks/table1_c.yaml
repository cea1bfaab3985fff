# table1_c: out-of-plane loop: grippers brought together and offset in y, tools pitched 0.7 rad: a 3D coil turn
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_c
description: 'out-of-plane loop: grippers brought together and offset in y, tools
  pitched 0.7 rad: a 3D coil turn'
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
- [-0.04097, 0.24004, 0.44991]
- [0.00017, 0.23811, 0.42229]
- [0.02593, 0.23184, 0.38015]
- [0.03714, 0.2289, 0.33166]
- [0.0359, 0.23758, 0.28269]
- [0.02336, 0.26418, 0.24283]
- [0.00245, 0.30588, 0.22678]
- [-0.01931, 0.34706, 0.24298]
- [-0.03366, 0.37197, 0.28329]
- [-0.03642, 0.37784, 0.33259]
- [-0.02595, 0.37156, 0.3809]
- [-0.00028, 0.36241, 0.42255]
- [0.04091, 0.3597, 0.44999]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.1, 0.26, 0.45]
    rotation_rad: [0.0, -0.5, 0.0]
  - position_m: [0.1, 0.34, 0.45]
    rotation_rad: [0.0, 0.5, 0.0]
- arms:
  - position_m: [-0.04, 0.24, 0.45]
    rotation_rad: [0.0, -0.7, 0.0]
  - position_m: [0.04, 0.36, 0.45]
    rotation_rad: [0.0, 0.7, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_c
  --path ''-0.10 0.26 0.45 0 -0.5 0 | 0.10 0.34 0.45 0 0.5 0; -0.04 0.24 0.45 0 -0.7
  0 | 0.04 0.36 0.45 0 0.7 0'' --description ''out-of-plane loop: grippers brought
  together and offset in y, tools pitched 0.7 rad: a 3D coil turn'' --json'

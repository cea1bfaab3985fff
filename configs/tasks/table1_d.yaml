# table1_d: twisted S: the tools rolled 0.7 rad about the fiber axis in opposite senses
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_d
description: 'twisted S: the tools rolled 0.7 rad about the fiber axis in opposite
  senses'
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
- [-0.15082, 0.30003, 0.39994]
- [-0.13252, 0.32719, 0.36231]
- [-0.11725, 0.34462, 0.31809]
- [-0.09958, 0.35059, 0.27182]
- [-0.07477, 0.34406, 0.22911]
- [-0.04075, 0.32572, 0.19783]
- [-4.0e-05, 0.29979, 0.18618]
- [0.04068, 0.27389, 0.19786]
- [0.0747, 0.25561, 0.22919]
- [0.09948, 0.24919, 0.27192]
- [0.11712, 0.25528, 0.31819]
- [0.13234, 0.27282, 0.36238]
- [0.15062, 0.3, 0.4]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.15, 0.3, 0.4]
    rotation_rad: [0.7, 0.0, 0.0]
  - position_m: [0.15, 0.3, 0.4]
    rotation_rad: [-0.7, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_d
  --path ''-0.15 0.30 0.40 0.7 0 0 | 0.15 0.30 0.40 -0.7 0 0'' --description ''twisted
  S: the tools rolled 0.7 rad about the fiber axis in opposite senses'' --json'

# table1_b: arc swung out of its vertical plane: grippers offset in y, tools yawed 0.3 rad
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_b
description: 'arc swung out of its vertical plane: grippers offset in y, tools yawed
  0.3 rad'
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
- [-0.15072, 0.22072, 0.39993]
- [-0.1333, 0.22627, 0.35342]
- [-0.11879, 0.23217, 0.30594]
- [-0.10149, 0.24103, 0.25991]
- [-0.07657, 0.25515, 0.21907]
- [-0.0419, 0.27545, 0.18968]
- [-0.00015, 0.30012, 0.1788]
- [0.04161, 0.32476, 0.1897]
- [0.0763, 0.34501, 0.21911]
- [0.10124, 0.35905, 0.25997]
- [0.11857, 0.36782, 0.306]
- [0.1331, 0.37365, 0.35349]
- [0.15052, 0.37917, 0.4]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.15, 0.22, 0.4]
    rotation_rad: [0.0, 0.0, 0.3]
  - position_m: [0.15, 0.38, 0.4]
    rotation_rad: [0.0, 0.0, 0.3]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_b
  --path ''-0.15 0.22 0.40 0 0 0.3 | 0.15 0.38 0.40 0 0 0.3'' --description ''arc
  swung out of its vertical plane: grippers offset in y, tools yawed 0.3 rad'' --json'

# table1_e: sideways U: both tools rolled 0.7 rad about the fiber axis, grippers brought in: the arc swings out of its plane
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_e
description: 'sideways U: both tools rolled 0.7 rad about the fiber axis, grippers
  brought in: the arc swings out of its plane'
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
- [-0.12112, 0.30003, 0.41973]
- [-0.10516, 0.32989, 0.38315]
- [-0.0996, 0.36046, 0.34401]
- [-0.09437, 0.39073, 0.30457]
- [-0.07935, 0.41961, 0.26681]
- [-0.04717, 0.44256, 0.23681]
- [-9.0e-05, 0.4517, 0.22489]
- [0.04698, 0.44256, 0.23685]
- [0.07914, 0.4196, 0.26687]
- [0.09413, 0.39072, 0.30464]
- [0.09935, 0.36044, 0.34407]
- [0.1049, 0.32986, 0.38321]
- [0.12085, 0.3, 0.41979]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.12, 0.3, 0.42]
    rotation_rad: [0.7, 0.0, 0.0]
  - position_m: [0.12, 0.3, 0.42]
    rotation_rad: [0.7, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_e
  --path ''-0.12 0.30 0.42 0.7 0 0 | 0.12 0.30 0.42 0.7 0 0'' --description ''sideways
  U: both tools rolled 0.7 rad about the fiber axis, grippers brought in: the arc
  swings out of its plane'' --json'

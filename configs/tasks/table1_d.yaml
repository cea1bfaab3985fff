# table1_d: twisted S: the tools rolled 1 rad about the fiber axis in opposite senses
# Target made by driving both grippers of the two-arm cell along recorded_path (see made_by); do not edit target_m by hand.
name: table1_d
description: 'twisted S: the tools rolled 1 rad about the fiber axis in opposite senses'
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
- [-0.15064, 0.30002, 0.39994]
- [-0.13151, 0.33586, 0.37114]
- [-0.11321, 0.35905, 0.33102]
- [-0.09251, 0.36647, 0.28632]
- [-0.06682, 0.35713, 0.24472]
- [-0.03536, 0.33298, 0.21472]
- [2.0e-05, 0.29988, 0.20371]
- [0.0354, 0.26678, 0.21472]
- [0.06685, 0.24266, 0.24475]
- [0.0925, 0.23337, 0.28638]
- [0.11313, 0.24087, 0.3311]
- [0.13137, 0.26414, 0.37121]
- [0.15047, 0.3, 0.4]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- arms:
  - position_m: [-0.15, 0.3, 0.4]
    rotation_rad: [1.0, 0.0, 0.0]
  - position_m: [0.15, 0.3, 0.4]
    rotation_rad: [-1.0, 0.0, 0.0]
made_by: 'coiler make-task --cell dual --fiber fiber_untrained_3d --name table1_d
  --path ''-0.15 0.30 0.40 1.0 0 0 | 0.15 0.30 0.40 -1.0 0 0'' --description ''twisted
  S: the tools rolled 1 rad about the fiber axis in opposite senses'' --json'

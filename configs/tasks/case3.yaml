# case3: 0.6 m fiber: tight winding through an intermediate pose
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case3
description: '0.6 m fiber: tight winding through an intermediate pose'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 2.5, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04996, -0.00193]
- [0.09994, -0.00297]
- [0.14949, 0.00321]
- [0.19556, 0.02221]
- [0.23145, 0.05664]
- [0.24904, 0.10308]
- [0.24418, 0.15253]
- [0.21971, 0.19587]
- [0.18259, 0.2292]
- [0.13936, 0.25427]
- [0.09435, 0.27603]
- [0.05074, 0.30045]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.25, y_m: 0.42, yaw_rad: 1.2}
- {x_m: 0.05, y_m: 0.3, yaw_rad: 2.6}
made_by: 'coiler make-task --name case3 --fiber fiber_0p6 --curvature 2.5 --path ''0.25
  0.42 1.2; 0.05 0.30 2.6'' --description ''0.6 m fiber: tight winding through an
  intermediate pose'' --json'

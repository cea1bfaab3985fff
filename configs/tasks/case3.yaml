# case3: 0.6 m fiber: tight winding through an intermediate pose
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case3
description: '0.6 m fiber: tight winding through an intermediate pose'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04996, -0.0019]
- [0.09994, -0.00286]
- [0.14948, 0.00341]
- [0.19552, 0.02248]
- [0.2314, 0.05691]
- [0.24905, 0.10333]
- [0.24428, 0.15279]
- [0.21985, 0.19616]
- [0.18273, 0.22948]
- [0.13948, 0.25451]
- [0.09442, 0.27618]
- [0.05073, 0.30044]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.25, y_m: 0.42, yaw_rad: 1.2}
- {x_m: 0.05, y_m: 0.3, yaw_rad: 2.6}
made_by: 'coiler make-task --name case3 --fiber fiber_0p6 --curvature 3.2 --path ''0.25
  0.42 1.2; 0.05 0.30 2.6'' --description ''0.6 m fiber: tight winding through an
  intermediate pose'' --json'

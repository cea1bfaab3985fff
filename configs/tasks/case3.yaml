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
- [0.09994, -0.00287]
- [0.14948, 0.00338]
- [0.19555, 0.0224]
- [0.23147, 0.05679]
- [0.24912, 0.10321]
- [0.24428, 0.15266]
- [0.21977, 0.19599]
- [0.18262, 0.22927]
- [0.13936, 0.25429]
- [0.09433, 0.27603]
- [0.05073, 0.30044]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.25, y_m: 0.42, yaw_rad: 1.2}
- {x_m: 0.05, y_m: 0.3, yaw_rad: 2.6}
made_by: 'coiler make-task --name case3 --fiber fiber_0p6 --curvature 3.2 --jitter
  0.25 --path ''0.25 0.42 1.2; 0.05 0.30 2.6'' --description ''0.6 m fiber: tight
  winding through an intermediate pose'' --json'

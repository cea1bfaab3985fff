# case4: 1.0 m fiber: wind into a large loop (part of a coil turn)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case4
description: '1.0 m fiber: wind into a large loop (part of a coil turn)'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 2.0, curvature_jitter_1_m: 0.15}
target_m:
- [-0.0, 0.0]
- [0.08288, 0.00764]
- [0.16212, 0.03296]
- [0.23181, 0.07824]
- [0.28404, 0.14281]
- [0.31083, 0.22135]
- [0.30728, 0.30424]
- [0.27394, 0.38023]
- [0.21627, 0.43996]
- [0.14227, 0.47772]
- [0.06032, 0.49156]
- [-0.02226, 0.48196]
- [-0.09915, 0.45036]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.3, y_m: 0.62, yaw_rad: 2.4}
- {x_m: -0.1, y_m: 0.45, yaw_rad: 3.6}
made_by: 'coiler make-task --name case4 --fiber fiber_1p0 --curvature 2.0 --jitter
  0.15 --path ''0.30 0.62 2.4; -0.10 0.45 3.6'' --description ''1.0 m fiber: wind
  into a large loop (part of a coil turn)'' --json'

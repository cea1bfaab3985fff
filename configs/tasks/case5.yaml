# case5: 1.0 m fiber: J bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case5
description: '1.0 m fiber: J bend'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 1.5, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, 0.0]
- [0.08163, -0.01528]
- [0.15742, -0.04979]
- [0.23134, -0.08825]
- [0.30998, -0.11533]
- [0.39281, -0.1142]
- [0.46457, -0.07344]
- [0.50344, -0.00063]
- [0.50314, 0.08225]
- [0.47752, 0.16144]
- [0.44663, 0.23883]
- [0.43107, 0.32042]
- [0.45067, 0.40068]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.45, y_m: 0.4, yaw_rad: 1.2}
made_by: 'coiler make-task --name case5 --fiber fiber_1p0 --curvature 1.5 --path ''0.45
  0.40 1.2'' --description ''1.0 m fiber: J bend'' --json'

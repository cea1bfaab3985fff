# case5: 1.0 m fiber: J bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case5
description: '1.0 m fiber: J bend'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 2.0, curvature_jitter_1_m: 0.15}
target_m:
- [0.0, 0.0]
- [0.08153, -0.01572]
- [0.15689, -0.05115]
- [0.23029, -0.0906]
- [0.30872, -0.11824]
- [0.39151, -0.11669]
- [0.46253, -0.07472]
- [0.49996, -0.00114]
- [0.49884, 0.08176]
- [0.4735, 0.16105]
- [0.44378, 0.23889]
- [0.42987, 0.32079]
- [0.45001, 0.40098]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.45, y_m: 0.4, yaw_rad: 1.2}
made_by: 'coiler make-task --name case5 --fiber fiber_1p0 --curvature 2.0 --jitter
  0.15 --path ''0.45 0.40 1.2'' --description ''1.0 m fiber: J bend'' --json'

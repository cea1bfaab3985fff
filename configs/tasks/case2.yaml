# case2: 0.6 m fiber: S bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case2
description: '0.6 m fiber: S bend'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 2.5, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, 0.0]
- [0.04882, -0.00979]
- [0.09334, -0.03244]
- [0.13619, -0.0582]
- [0.18222, -0.07749]
- [0.23186, -0.08044]
- [0.27749, -0.06096]
- [0.3092, -0.02269]
- [0.32506, 0.02459]
- [0.33224, 0.07407]
- [0.34143, 0.12318]
- [0.36259, 0.16827]
- [0.39999, 0.20093]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.4, y_m: 0.2, yaw_rad: 0.6}
made_by: 'coiler make-task --name case2 --fiber fiber_0p6 --curvature 2.5 --path ''0.40
  0.20 0.6'' --description ''0.6 m fiber: S bend'' --json'

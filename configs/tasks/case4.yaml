# case4: 1.0 m fiber: wind into a large loop (part of a coil turn)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case4
description: '1.0 m fiber: wind into a large loop (part of a coil turn)'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 1.5, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, -0.0]
- [0.08291, 0.00743]
- [0.16224, 0.03244]
- [0.23204, 0.07755]
- [0.28424, 0.14212]
- [0.31089, 0.22071]
- [0.30727, 0.30361]
- [0.27391, 0.37959]
- [0.21623, 0.43931]
- [0.1423, 0.4772]
- [0.06038, 0.49126]
- [-0.02222, 0.48189]
- [-0.09915, 0.45036]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.3, y_m: 0.62, yaw_rad: 2.4}
- {x_m: -0.1, y_m: 0.45, yaw_rad: 3.6}
made_by: 'coiler make-task --name case4 --fiber fiber_1p0 --curvature 1.5 --path ''0.30
  0.62 2.4; -0.10 0.45 3.6'' --description ''1.0 m fiber: wind into a large loop (part
  of a coil turn)'' --json'

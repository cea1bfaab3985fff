# case4: 1.0 m fiber: wind into a large loop (part of a coil turn)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case4
description: '1.0 m fiber: wind into a large loop (part of a coil turn)'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.08272, 0.00897]
- [0.1608, 0.03758]
- [0.22831, 0.08608]
- [0.27872, 0.15212]
- [0.30565, 0.23067]
- [0.30407, 0.31365]
- [0.27251, 0.39037]
- [0.21499, 0.45018]
- [0.14009, 0.486]
- [0.0576, 0.49595]
- [-0.02442, 0.48226]
- [-0.10087, 0.44941]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: -0.1, y_m: 0.45, yaw_rad: 3.6}
made_by: 'coiler make-task --name case4 --fiber fiber_1p0 --path ''-0.10 0.45 3.6''
  --description ''1.0 m fiber: wind into a large loop (part of a coil turn)'' --json'

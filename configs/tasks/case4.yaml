# case4: 1.0 m fiber: wind into a large loop (part of a coil turn)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case4
description: '1.0 m fiber: wind into a large loop (part of a coil turn)'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 2.0, curvature_jitter_1_m: 0.15}
target_m:
- [-0.0, -0.0]
- [0.08291, 0.0074]
- [0.16228, 0.0323]
- [0.23216, 0.07728]
- [0.28447, 0.14177]
- [0.31116, 0.22034]
- [0.30748, 0.30323]
- [0.27404, 0.37918]
- [0.21635, 0.43889]
- [0.14239, 0.47673]
- [0.06049, 0.49088]
- [-0.02213, 0.48164]
- [-0.09916, 0.45036]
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

# case5: 1.0 m fiber: J bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case5
description: '1.0 m fiber: J bend'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 2.0, curvature_jitter_1_m: 0.15}
target_m:
- [-0.0, 0.0]
- [0.08155, -0.01563]
- [0.15697, -0.05092]
- [0.23044, -0.09023]
- [0.30891, -0.11778]
- [0.39171, -0.11631]
- [0.46289, -0.07459]
- [0.50065, -0.00119]
- [0.49984, 0.08171]
- [0.47458, 0.16103]
- [0.4447, 0.23881]
- [0.4304, 0.32064]
- [0.45001, 0.40097]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.45, y_m: 0.4, yaw_rad: 1.2}
made_by: 'coiler make-task --name case5 --fiber fiber_1p0 --curvature 2.0 --jitter
  0.15 --path ''0.45 0.40 1.2'' --description ''1.0 m fiber: J bend'' --json'

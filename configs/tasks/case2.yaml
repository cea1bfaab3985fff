# case2: 0.6 m fiber: S bend
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case2
description: '0.6 m fiber: S bend'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04872, -0.01021]
- [0.0928, -0.03369]
- [0.13524, -0.06013]
- [0.1812, -0.07954]
- [0.23086, -0.08189]
- [0.2761, -0.06151]
- [0.30722, -0.02275]
- [0.32293, 0.02459]
- [0.33051, 0.07401]
- [0.34029, 0.12301]
- [0.36179, 0.16795]
- [0.39926, 0.20055]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.4, y_m: 0.2, yaw_rad: 0.6}
made_by: 'coiler make-task --name case2 --fiber fiber_0p6 --path ''0.40 0.20 0.6''
  --description ''0.6 m fiber: S bend'' --json'

# adapt_soft: untrained soft fiber (E x0.6, mu 0.2): the U of case1
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: adapt_soft
description: 'untrained soft fiber (E x0.6, mu 0.2): the U of case1'
fiber: fiber_0p6_soft
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [-0.0, -0.0]
- [0.04967, 0.00508]
- [0.09711, 0.02065]
- [0.13967, 0.04672]
- [0.17442, 0.08252]
- [0.19847, 0.12622]
- [0.20946, 0.17486]
- [0.20608, 0.22461]
- [0.18843, 0.27125]
- [0.15804, 0.31079]
- [0.11763, 0.34001]
- [0.07067, 0.3568]
- [0.0209, 0.36019]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name adapt_soft --fiber fiber_0p6_soft --curvature 3.2
  --jitter 0.25 --path ''0.02 0.36 3.1416'' --description ''untrained soft fiber (E
  x0.6, mu 0.2): the U of case1'' --json'

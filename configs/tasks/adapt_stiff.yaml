# adapt_stiff: untrained stiff fiber (E x2, mu 0.5): the U of case1
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: adapt_stiff
description: 'untrained stiff fiber (E x2, mu 0.5): the U of case1'
fiber: fiber_0p6_stiff
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, 0.0]
- [0.04967, 0.00509]
- [0.0971, 0.02068]
- [0.13964, 0.04678]
- [0.17437, 0.0826]
- [0.19842, 0.12631]
- [0.20943, 0.17495]
- [0.20609, 0.2247]
- [0.18847, 0.27135]
- [0.15809, 0.31089]
- [0.11765, 0.34008]
- [0.07067, 0.35682]
- [0.0209, 0.36019]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name adapt_stiff --fiber fiber_0p6_stiff --curvature
  3.2 --jitter 0.25 --path ''0.02 0.36 3.1416'' --description ''untrained stiff fiber
  (E x2, mu 0.5): the U of case1'' --json'

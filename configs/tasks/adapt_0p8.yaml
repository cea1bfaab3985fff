# adapt_0p8: untrained 0.8 m fiber: the U of case1 scaled to 0.8 m
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: adapt_0p8
description: 'untrained 0.8 m fiber: the U of case1 scaled to 0.8 m'
fiber: fiber_0p8
dimension: 2
initial: {curvature_1_m: 2.4, curvature_jitter_1_m: 0.2}
target_m:
- [-0.0, -0.0]
- [0.06622, 0.00685]
- [0.12948, 0.02758]
- [0.18633, 0.06217]
- [0.23283, 0.10975]
- [0.26499, 0.16796]
- [0.27957, 0.23284]
- [0.27487, 0.29915]
- [0.25115, 0.36127]
- [0.21057, 0.41394]
- [0.15674, 0.45299]
- [0.09419, 0.47558]
- [0.02784, 0.48018]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.027, y_m: 0.48, yaw_rad: 3.1416}
made_by: 'coiler make-task --name adapt_0p8 --fiber fiber_0p8 --curvature 2.4 --jitter
  0.2 --path ''0.027 0.48 3.1416'' --description ''untrained 0.8 m fiber: the U of
  case1 scaled to 0.8 m'' --json'

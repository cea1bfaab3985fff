# reel_0p6_half: 0.6 m fiber: wind half a turn onto a small reel (pi)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: reel_0p6_half
description: '0.6 m fiber: wind half a turn onto a small reel (pi)'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 4.0, curvature_jitter_1_m: 0.1}
target_m:
- [0.0, -0.0]
- [0.04494, 0.01959]
- [0.07593, 0.05843]
- [0.09596, 0.10415]
- [0.10844, 0.15251]
- [0.11279, 0.20223]
- [0.10286, 0.25086]
- [0.07008, 0.28687]
- [0.02248, 0.28243]
- [-0.00082, 0.24085]
- [0.01194, 0.19317]
- [0.03821, 0.15067]
- [0.06204, 0.10674]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 60.0
randomize_fiber: true
recorded_path:
- {x_m: 0.101, y_m: 0.48, yaw_rad: 2.342}
- {x_m: 0.015, y_m: 0.499, yaw_rad: 2.285}
- {x_m: -0.077, y_m: 0.488, yaw_rad: 2.227}
- {x_m: -0.109, y_m: 0.459, yaw_rad: 2.386}
- {x_m: -0.141, y_m: 0.418, yaw_rad: 2.584}
- {x_m: -0.159, y_m: 0.383, yaw_rad: 2.742}
- {x_m: -0.173, y_m: 0.337, yaw_rad: 2.94}
- {x_m: -0.178, y_m: 0.3, yaw_rad: 3.099}
- {x_m: -0.176, y_m: 0.265, yaw_rad: 3.257}
- {x_m: -0.167, y_m: 0.223, yaw_rad: 3.455}
- {x_m: -0.155, y_m: 0.192, yaw_rad: 3.613}
- {x_m: -0.133, y_m: 0.159, yaw_rad: 3.811}
- {x_m: -0.113, y_m: 0.137, yaw_rad: 3.97}
- {x_m: -0.09, y_m: 0.119, yaw_rad: 4.128}
- {x_m: -0.06, y_m: 0.103, yaw_rad: 4.326}
- {x_m: -0.035, y_m: 0.095, yaw_rad: 4.485}
- {x_m: -0.005, y_m: 0.091, yaw_rad: 4.683}
- {x_m: 0.018, y_m: 0.093, yaw_rad: 4.841}
- {x_m: 0.04, y_m: 0.097, yaw_rad: 5.0}
- {x_m: 0.063, y_m: 0.107, yaw_rad: 5.198}
made_by: 'coiler make-task --name reel_0p6_half --fiber fiber_0p6 --curvature 4.0
  --jitter 0.1 --reel ''0.05 0.24 0.05'' --wrap 3.141593 --path ''0.101 0.480 2.342;
  0.015 0.499 2.285; -0.077 0.488 2.227; -0.109 0.459 2.386; -0.141 0.418 2.584; -0.159
  0.383 2.742; -0.173 0.337 2.940; -0.178 0.300 3.099; -0.176 0.265 3.257; -0.167
  0.223 3.455; -0.155 0.192 3.613; -0.133 0.159 3.811; -0.113 0.137 3.970; -0.090
  0.119 4.128; -0.060 0.103 4.326; -0.035 0.095 4.485; -0.005 0.091 4.683; 0.018 0.093
  4.841; 0.040 0.097 5.000; 0.063 0.107 5.198'' --time-limit 60 --description ''0.6
  m fiber: wind half a turn onto a small reel (pi)'' --json'
reel:
  center_m: [0.05, 0.24]
  radius_m: 0.05
wrap_target_rad: 3.141593

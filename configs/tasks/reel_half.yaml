# reel_half: 1.0 m fiber: wind half a turn onto a reel (pi)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: reel_half
description: '1.0 m fiber: wind half a turn onto a reel (pi)'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 3.5, curvature_jitter_1_m: 0.1}
target_m:
- [0.0, 0.0]
- [0.06576, 0.04645]
- [0.09956, 0.12221]
- [0.11983, 0.20301]
- [0.13389, 0.28512]
- [0.1388, 0.3682]
- [0.11537, 0.44668]
- [0.04417, 0.48139]
- [-0.0216, 0.43699]
- [-0.02699, 0.35587]
- [-0.00356, 0.27596]
- [0.02381, 0.19725]
- [0.04766, 0.11742]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 60.0
randomize_fiber: true
recorded_path:
- {x_m: -0.35, y_m: 0.611, yaw_rad: 9.119}
- {x_m: -0.367, y_m: 0.537, yaw_rad: 9.293}
- {x_m: -0.37, y_m: 0.463, yaw_rad: 9.466}
- {x_m: -0.361, y_m: 0.392, yaw_rad: 9.64}
- {x_m: -0.34, y_m: 0.327, yaw_rad: 9.814}
- {x_m: -0.31, y_m: 0.268, yaw_rad: 9.988}
- {x_m: -0.271, y_m: 0.217, yaw_rad: 10.162}
- {x_m: -0.226, y_m: 0.175, yaw_rad: 10.336}
- {x_m: -0.177, y_m: 0.143, yaw_rad: 10.51}
- {x_m: -0.124, y_m: 0.121, yaw_rad: 10.684}
- {x_m: -0.072, y_m: 0.109, yaw_rad: 10.858}
- {x_m: -0.02, y_m: 0.106, yaw_rad: 11.032}
- {x_m: 0.029, y_m: 0.112, yaw_rad: 11.206}
- {x_m: 0.049, y_m: 0.117, yaw_rad: 11.28}
made_by: 'coiler make-task --name reel_half --fiber fiber_1p0 --curvature 3.5 --jitter
  0.1 --reel ''0.05 0.40 0.08'' --wrap 3.141593 --path ''-0.350 0.611 9.119; -0.367
  0.537 9.293; -0.370 0.463 9.466; -0.361 0.392 9.640; -0.340 0.327 9.814; -0.310
  0.268 9.988; -0.271 0.217 10.162; -0.226 0.175 10.336; -0.177 0.143 10.510; -0.124
  0.121 10.684; -0.072 0.109 10.858; -0.020 0.106 11.032; 0.029 0.112 11.206; 0.049
  0.117 11.280'' --time-limit 60 --description ''1.0 m fiber: wind half a turn onto
  a reel (pi)'' --json'
reel:
  center_m: [0.05, 0.4]
  radius_m: 0.08
wrap_target_rad: 3.141593

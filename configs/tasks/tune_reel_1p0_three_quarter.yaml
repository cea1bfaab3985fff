# tune_reel_1p0_three_quarter: 1.0 m fiber (tuning task, not a test case): wind about three quarters of a turn (4.93 rad, 282 deg) onto a reel
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: tune_reel_1p0_three_quarter
description: '1.0 m fiber (tuning task, not a test case): wind about three quarters
  of a turn (4.93 rad, 282 deg) onto a reel'
fiber: fiber_1p0
dimension: 2
initial: {curvature_1_m: 3.5, curvature_jitter_1_m: 0.1}
target_m:
- [0.0, 0.0]
- [0.05916, 0.05333]
- [0.08043, 0.13354]
- [0.08904, 0.21641]
- [0.0934, 0.29962]
- [0.09172, 0.38288]
- [0.06847, 0.46192]
- [-0.00021, 0.5014]
- [-0.06894, 0.46163]
- [-0.07173, 0.3828]
- [-0.00557, 0.33917]
- [0.07377, 0.36105]
- [0.15074, 0.39293]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 60.0
randomize_fiber: true
recorded_path:
- {x_m: -0.241, y_m: 0.6, yaw_rad: 3.234}
- {x_m: -0.407, y_m: 0.573, yaw_rad: 2.968}
- {x_m: -0.414, y_m: 0.5, yaw_rad: 3.142}
- {x_m: -0.408, y_m: 0.43, yaw_rad: 3.316}
- {x_m: -0.39, y_m: 0.364, yaw_rad: 3.49}
- {x_m: -0.362, y_m: 0.304, yaw_rad: 3.664}
- {x_m: -0.326, y_m: 0.252, yaw_rad: 3.838}
- {x_m: -0.283, y_m: 0.209, yaw_rad: 4.011}
- {x_m: -0.235, y_m: 0.175, yaw_rad: 4.185}
- {x_m: -0.185, y_m: 0.152, yaw_rad: 4.359}
- {x_m: -0.133, y_m: 0.137, yaw_rad: 4.533}
- {x_m: -0.082, y_m: 0.133, yaw_rad: 4.707}
- {x_m: -0.033, y_m: 0.137, yaw_rad: 4.881}
- {x_m: 0.011, y_m: 0.148, yaw_rad: 5.055}
- {x_m: 0.051, y_m: 0.167, yaw_rad: 5.229}
- {x_m: 0.086, y_m: 0.19, yaw_rad: 5.403}
- {x_m: 0.113, y_m: 0.217, yaw_rad: 5.577}
- {x_m: 0.135, y_m: 0.247, yaw_rad: 5.751}
- {x_m: 0.149, y_m: 0.278, yaw_rad: 5.925}
- {x_m: 0.158, y_m: 0.309, yaw_rad: 6.098}
- {x_m: 0.161, y_m: 0.338, yaw_rad: 6.272}
- {x_m: 0.159, y_m: 0.365, yaw_rad: 6.446}
- {x_m: 0.153, y_m: 0.388, yaw_rad: 6.62}
- {x_m: 0.151, y_m: 0.394, yaw_rad: 6.67}
made_by: 'coiler make-task --name tune_reel_1p0_three_quarter --fiber fiber_1p0 --curvature
  3.5 --jitter 0.1 --reel ''0.0 0.42 0.08'' --wrap 4.93 --path ''-0.241 0.600 3.234;
  -0.407 0.573 2.968; -0.414 0.500 3.142; -0.408 0.430 3.316; -0.390 0.364 3.490;
  -0.362 0.304 3.664; -0.326 0.252 3.838; -0.283 0.209 4.011; -0.235 0.175 4.185;
  -0.185 0.152 4.359; -0.133 0.137 4.533; -0.082 0.133 4.707; -0.033 0.137 4.881;
  0.011 0.148 5.055; 0.051 0.167 5.229; 0.086 0.190 5.403; 0.113 0.217 5.577; 0.135
  0.247 5.751; 0.149 0.278 5.925; 0.158 0.309 6.098; 0.161 0.338 6.272; 0.159 0.365
  6.446; 0.153 0.388 6.620; 0.151 0.394 6.670'' --time-limit 60 --description ''1.0
  m fiber (tuning task, not a test case): wind about three quarters of a turn (4.93
  rad, 282 deg) onto a reel'' --json'
reel:
  center_m: [0.0, 0.42]
  radius_m: 0.08
wrap_target_rad: 4.93

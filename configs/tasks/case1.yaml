# case1: 0.6 m fiber: wind the open arc into a U (half a turn of a coil)
# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.
name: case1
description: '0.6 m fiber: wind the open arc into a U (half a turn of a coil)'
fiber: fiber_0p6
dimension: 2
initial: {curvature_1_m: 3.2, curvature_jitter_1_m: 0.25}
target_m:
- [0.0, -0.0]
- [0.04967, 0.00509]
- [0.0971, 0.02067]
- [0.13965, 0.04675]
- [0.1744, 0.08256]
- [0.19845, 0.12626]
- [0.20944, 0.17491]
- [0.20608, 0.22466]
- [0.18844, 0.2713]
- [0.15806, 0.31084]
- [0.11763, 0.34005]
- [0.07066, 0.35681]
- [0.02089, 0.36019]
tolerance_m: 0.01
hold_s: 1.0
time_limit_s: 30.0
randomize_fiber: true
recorded_path:
- {x_m: 0.02, y_m: 0.36, yaw_rad: 3.1416}
made_by: 'coiler make-task --name case1 --fiber fiber_0p6 --curvature 3.2 --jitter
  0.25 --path ''0.02 0.36 3.1416'' --description ''0.6 m fiber: wind the open arc
  into a U (half a turn of a coil)'' --json'

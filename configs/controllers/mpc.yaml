# Linearised keypoint MPC (controllers.config.MPCConfig). Planar task: u = (vx, vy, wz); bounds per input.
# Weights, relative to keypoint errors in m^2 (weight 1 per keypoint): an effort of 0.02 at 0.08 m/s costs as much as a
# 3 mm error on all 13 keypoints, so effort only shapes the final approach; the rate weight 0.2 at the per-tick
# acceleration bound (0.04 m/s) is worth a ~5 mm error: smooth but never dominant. wz weights are 10x smaller because
# its magnitudes are ~7x larger (0.6 rad/s vs 0.08 m/s). Horizon 1 s: the gripper crosses ~8 cm at the speed bound,
# about the corrections a task needs near the end, and the far keypoints respond within it.
horizon: 10                  # steps of dt_s: 1 s look-ahead
dt_s: 0.1                    # the 10 Hz loop period
keypoint_weight: 1.0         # default per-keypoint weight (tasks may give their own)
terminal_weight: 5.0         # factor on the keypoint weights at k = H
effort_weight: [0.02, 0.02, 0.002]
rate_weight: [0.2, 0.2, 0.02]
twist_max: [0.08, 0.08, 0.6]     # m/s, m/s, rad/s
accel_max: [0.4, 0.4, 3.0]       # m/s^2, m/s^2, rad/s^2
workspace_min_m: [-0.65, 0.0]   # gripper box in the table frame (m): the fiber lies in y >= 0, clip at the origin
workspace_max_m: [0.65, 0.65]   # tasks override it (ControlTarget); the UR5 (base at (0.10, 0.85)) reaches ~0.85 m at table height
overstretch_fraction: 0.97   # |gripper - clip| <= 0.97 * fiber length (tangent half-plane); the loop stops at 0.98 L
base_keepout_radius_m: 0.30 # the gripper stays 0.30 m from the UR5 base axis: nearer, damped least squares let the TCP sink 6.5 mm (case4)
yaw_deviation_max_rad: 2.0   # |gripper yaw - clip->gripper chord| (rad), when the caller passes the yaw; training data: +-1.2 / +-1.8 rad
min_height_m: 0.005          # 3D tasks only
cost_scale: 100.0
osqp:
  check_termination: 5
  eps_abs: 1.0e-5
  eps_rel: 1.0e-5
  max_iter: 2000
  time_limit_s: 0.02
  rho: 0.1
  adaptive_rho: true
  adaptive_rho_interval: 25  # fixed: OSQP's automatic interval (0) is timed from the setup, i.e. load-dependent

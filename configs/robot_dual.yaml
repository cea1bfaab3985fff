# The two UR5s of the two-arm cell (sim_rig.dual_config.DualRobotConfig), arm 0 (holds the fiber's start) first.
# They face each other across the table along x, 1.2 m apart; at home (pan 0) a UR5 reaches along its base -x, so
# arm 0 is yawed 180 deg (reaches +x) and arm 1 not (reaches -x). TCP and drawn gripper as in configs/robot.yaml: the
# grip point 0.10 m below the flange and 0.10 m back along flange -x; at reset flange x points out of the fiber at
# each end, so each wrist stands beyond its fiber end and the end markers stay visible from above.
# Limits as configs/robot.yaml (UR5 technical specification; conservative servo acceleration and jerk).
arms:
  - base_position_m: [-0.60, 0.30, 0.0]
    base_yaw_rad: 3.1415927
    tcp_offset_m: [-0.10, 0.0, 0.10]
    home_rad: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    servo_hz: 500.0
    limits: &ur5_limits
      position_min_rad: [-6.2832, -6.2832, -3.1416, -6.2832, -6.2832, -6.2832]
      position_max_rad: [6.2832, 6.2832, 3.1416, 6.2832, 6.2832, 6.2832]
      velocity_max_rad_s: [3.1416, 3.1416, 3.1416, 3.1416, 3.1416, 3.1416]
      acceleration_max_rad_s2: [4.0, 4.0, 4.0, 8.0, 8.0, 8.0]
      jerk_max_rad_s3: [40.0, 40.0, 40.0, 80.0, 80.0, 80.0]
  - base_position_m: [0.60, 0.30, 0.0]
    base_yaw_rad: 0.0
    tcp_offset_m: [-0.10, 0.0, 0.10]
    home_rad: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    servo_hz: 500.0
    limits: *ur5_limits

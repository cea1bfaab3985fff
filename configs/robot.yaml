# UR5 (CB3) as mounted in the cell. Limits: Universal Robots UR5 technical specification (joint ranges +-360 deg,
# max joint speed 180 deg/s); acceleration and jerk are conservative servo limits for this task.
base_position_m: [0.45, -0.40, 0.0]
base_yaw_rad: 0.0
tcp_offset_m: [0.0, 0.0, 0.10]
home_rad: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
servo_hz: 500.0
limits:
  position_min_rad: [-6.2832, -6.2832, -3.1416, -6.2832, -6.2832, -6.2832]
  position_max_rad: [6.2832, 6.2832, 3.1416, 6.2832, 6.2832, 6.2832]
  velocity_max_rad_s: [3.1416, 3.1416, 3.1416, 3.1416, 3.1416, 3.1416]
  acceleration_max_rad_s2: [4.0, 4.0, 4.0, 8.0, 8.0, 8.0]
  jerk_max_rad_s3: [40.0, 40.0, 40.0, 80.0, 80.0, 80.0]

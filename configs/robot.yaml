# UR5 (CB3) as mounted in the cell (coiler.core.schemas.RobotConfig). Limits: Universal Robots UR5 technical specification
# (joint ranges +-360 deg, elbow +-180 deg as in UR's ROS description, max joint speed 180 deg/s); acceleration and
# jerk are conservative servo limits for this task.
# Base: DH frame 0 on the table at (0.10, 0.85) m, on the far side of the fiber's half-plane from the clip, yawed +90 deg
# so that at home (pan 0) the arm reaches towards -y. Chosen so that the arm does not pass between the overhead camera
# and the fiber: with the base behind the clip (0, -0.20) the upper arm and forearm covered most markers of every task
# (the sensor lost the fiber at reset). From here only the gripper hides the last marker (anchored by kinematics), and
# the forearm crosses the fiber only when the gripper works beyond it. Reach checked by IK (tool down, TCP at table
# height) for the initial layouts and all task paths (coiler make-task for case1-5).
base_position_m: [0.10, 0.85, 0.0]
base_yaw_rad: 1.5707963
# TCP: the fiber grip point, 0.10 m out of the flange (below it, tool down) and 0.10 m back along flange -x: at reset
# flange x points along the fiber tangent out of the fiber, so the wrist stands beyond the fiber end and the end
# marker stays visible from above (sim_rig/make_urdf.py draws the gripper around this point).
tcp_offset_m: [-0.10, 0.0, 0.10]
home_rad: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
servo_hz: 500.0
limits:
  position_min_rad: [-6.2832, -6.2832, -3.1416, -6.2832, -6.2832, -6.2832]
  position_max_rad: [6.2832, 6.2832, 3.1416, 6.2832, 6.2832, 6.2832]
  velocity_max_rad_s: [3.1416, 3.1416, 3.1416, 3.1416, 3.1416, 3.1416]
  acceleration_max_rad_s2: [4.0, 4.0, 4.0, 8.0, 8.0, 8.0]
  jerk_max_rad_s3: [40.0, 40.0, 40.0, 80.0, 80.0, 80.0]

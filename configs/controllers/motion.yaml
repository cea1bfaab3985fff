# Twist -> UR5 joint commands (controllers.config.MotionConfig). Limits themselves come from configs/robot.yaml.
velocity_scale: 0.5          # use half the UR5 joint speed limit (3.14 rad/s): fiber work is slow, margins help
acceleration_scale: 1.0
jerk_scale: 1.0
manipulability_threshold: 0.01   # m^3; the home pose has ~0.08
damping_max: 0.05
position_margin_rad: 0.05
approach_scale: 0.5
height_gain: 2.0             # 1/s
tilt_gain: 2.0               # 1/s
feedback_speed_max: 0.05     # m/s
feedback_rate_max: 0.5       # rad/s
# Cartesian twist shaping (Ruckig, velocity interface, on the 6 twist components): the TCP twist itself is jerk-limited,
# then mapped to joint velocities every servo cycle, so the TCP stays in its plane while a twist changes.
linear_acceleration_max_m_s2: 1.0
linear_jerk_max_m_s3: 15.0       # a 0.04 m/s step: ~100 ms ramp, ~52 ms lag (coiler bench mpc: twist_step_lag_ms); 20 would give 47 ms but outruns the joint jerk limits (40 rad/s³) near home
angular_acceleration_max_rad_s2: 4.0
angular_jerk_max_rad_s3: 60.0        # yaw about the TCP swings the wrist: higher values make the joint-space filter bind
cartesian_synchronization: phase
synchronization: time
tcp_floor_m: 2.0e-5          # table frame z = 0 is the table top: the lowest height the TCP is steered to (0.02 mm above it)
floor_zone_m: 2.0e-4         # ...and is pushed up when lower than 0.22 mm (it holds the 1 mm fiber's axis at 0.5 mm)
floor_gain: 5.0              # 1/s, approach from above: below ~1/(4 x the ~45 ms jerk-limited lag), so it does not overshoot
floor_push_gain: 20.0        # 1/s, push-up inside the zone
# The hard limit (every servo command, any path: direct, limit filter, stops, errors): a command whose TCP (forward
# kinematics of the commanded joints) would be lower is projected back onto this height, its downward joint velocity
# removed (status 'floor': the jerk limits yield). Table top + 0.01 mm: the TCP at z = 0 is the tool on the table top;
# the 0.01 mm cover the rig's joint-space interpolation between commands (< 1 µm at the servo step) and rounding
# between kinematics evaluations (~1e-16 m); below tcp_floor_m so that the steering above never reaches it.
tcp_limit_m: 1.0e-5

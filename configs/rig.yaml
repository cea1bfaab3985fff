# The simulated cell (sim_rig.config.RigConfig). Table frame: origin on the table top at the clip, z up; the fiber
# leaves the clip along +x and works in the half-plane y >= 0; the UR5 stands behind the clip (configs/robot.yaml).
solver_iterations: 10
table_size_m: [2.4, 1.6]
table_center_m: [0.0, 0.3]
table_friction: 1.0          # Bullet multiplies coefficients; the fiber's is set so that the product is the fiber's mu
table_rgba: [0.30, 0.32, 0.36, 1.0]
clip_position_m: [0.0, 0.0]
clip_yaw_rad: 0.0
initial_layout:
  curvature_1_m: 4.0         # a 0.25 m radius arc turning left: 138 deg for 0.6 m, 229 deg for 1.0 m
settle_s: 0.5
randomize: false             # true: friction, stiffness, damping, marker jitter drawn per seed (configs/fibers ranges)
command_timeout_s: 0.05
ik_iterations: 200
ik_tolerance_m: 1.0e-5
gripper_yaw_offset_rad: 0.0
# fiber_model: segments / physics_hz / ... (sim_rig.fiber.FiberModelConfig); the defaults are the validated ones

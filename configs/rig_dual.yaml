# The two-arm cell (sim_rig.dual_config.DualRigConfig): two UR5s face each other along x (configs/robot_dual.yaml),
# each tool holds one end of the fiber, which hangs between them. Table frame: z up, origin on the table top.
solver_iterations: 30        # with contact_erp 0.8: a loop pulled tight sinks <= 0.1 diameter into itself (measured)
contact_erp: 0.8
table_size_m: [2.4, 1.6]
table_center_m: [0.0, 0.3]
table_friction: 1.0
table_rgba: [0.30, 0.32, 0.36, 1.0]
span_center_m: [0.0, 0.3]
span_m: 0.40                 # grip points 0.40 m apart at reset
hold_height_m: 0.40          # 0.40 m above the table: the 0.6 m fiber hangs clear, the 1.0 m fiber lies on the table
settle_s: 1.0
randomize: false             # true: friction, stiffness, damping, marker jitter drawn per seed (configs/fibers ranges)
command_timeout_s: 0.05
ik_iterations: 200
ik_tolerance_m: 1.0e-5
slip_error_m: 0.002
fiber_model:
  self_collision: true       # non-adjacent segments collide (needs every segment a capsule)
  contact_every: 1

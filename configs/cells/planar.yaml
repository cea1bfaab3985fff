# The planar one-arm cell (the paper's Table 2; tasks case1 ... case5): one UR5 holds the fiber's free end on the table,
# the other end is clipped at the origin; an overhead camera. The files named here hold the details (not repeated).
name: planar
description: one UR5 drives the fiber's free end on the table (the other end clipped); an overhead camera
dimension: 2                      # keypoints (N, 2) on the table plane
setup: table_one_arm              # the physical trial set-up (coiler.trial.CELL_SETUPS): rig, seeded start, sensor, motion
rig: rig.yaml                     # table, clip, fiber layout at reset, physics (sim_rig.config.RigConfig)
robots: robot.yaml                # the arm: its mount (base position, yaw), TCP, limits, servo rate
arms:
  - twist: [vx_m_s, vy_m_s, wz_rad_s]   # its control: the TCP's planar twist (table frame)
    holds_marker: -1                    # the last marker (the driven end)
cameras: camera.yaml              # the overhead camera (one camera)
perception: perception.yaml       # the one-view marker sensor
mpc: controllers/mpc.yaml
model_cell: planar_one_arm        # the model manifest's name of this layout (coiler.predictor.manifest.cell_name)
safety:                           # the rules asked every tick, in order (thresholds: loop.yaml), before the shared ones
  rules: [tcp_height, overstretch_from_clip, gripper_slip]
rerun: true                       # coiler run --rerun records run.rrd on this cell

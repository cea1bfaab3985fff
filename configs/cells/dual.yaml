# The 3D two-arm cell (the paper's Table 1; tasks table1_a ... table1_e): two UR5s hold the fiber's two ends in the air,
# facing each other across the table; an overhead and an oblique camera. The files named here hold the details.
name: dual
description: two UR5s hold the fiber's two ends in the air; an overhead and an oblique camera
dimension: 3                      # keypoints (N, 3)
setup: hanging_two_arms           # the physical trial set-up (coiler.trial.CELL_SETUPS): rig, hanging start, sensor, motion
rig: rig_dual.yaml                # table, hanging start, physics (sim_rig.dual_config.DualRigConfig)
robots: robot_dual.yaml           # both arms: their mounts (base positions, yaws), TCPs, limits, servo rate; arm 0 first
arms:
  - twist: [vx_m_s, vy_m_s, vz_m_s, wx_rad_s, wy_rad_s, wz_rad_s]   # arm 0: the TCP's spatial twist (table frame)
    holds_marker: 0                                                  # the fiber's start
  - twist: [vx_m_s, vy_m_s, vz_m_s, wx_rad_s, wy_rad_s, wz_rad_s]   # arm 1
    holds_marker: -1                                                 # its end
cameras: cameras_dual.yaml        # the camera set: overhead, oblique (sim_rig.camera.CameraSetConfig)
perception: perception_dual.yaml  # the two-view 3D sensor
mpc: controllers/mpc_dual.yaml
model_cell: dual_two_arm
safety:
  rules: [table_clearance, overstretch_between_grippers, gripper_slip]
rerun: false                      # not yet: run.rrd is recorded on the planar cell only

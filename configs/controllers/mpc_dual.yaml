# The two-arm cell's settings of the linearised keypoint MPC (controllers.config.MPCConfig, the schema of every cell;
# controllers.mpc.LinearizedMPC with the two-arm control layout): u = [arm 0 twist, arm 1 twist] (12,),
# each (vx, vy, vz m/s, wx, wy, wz rad/s) of the TCP point, table frame. Per-component lists are used for both arms.
# Bounds per component as the planar MPC's (configs/controllers/mpc.yaml): linear like its vx, vy, angular like its wz.
# Angular effort / rate weights are 10x the planar wz's (0.02 / 0.2, the linear components' values): tuned with pignn on
# the two-arm tuning tasks tune_dual_{yaw,roll,loop} (6 seeds each, never the table1_* test tasks). Successes on
# yaw + roll: x1 (planar wz) 9/12, x10 12/12 (yaw error 0.35 vs 0.69 cm), x100 6/12 (roll stalls at 1.0-1.5 cm: the
# tools can no longer turn enough). At x1 the tools chattered in rotation after the closest approach, where the learned
# rotation columns are weakest, and the shape drifted off again before the 1 s hold.
# On the Table 1 suite x10 removed those failures but stalls the 0.7 rad tool rolls of table1_d/e for the learned
# models (their rotation columns are ~4x smaller than fkm's): docs/trials.md, Table 1, diagnosis.
# Then (issue 24 item 4) the angular *effort* weight went to 0 and an end-of-plan weight (end_twist_weight) took its
# place: an effort weight holds back every sustained rotation, most of all one the model believes weak, while the rate
# weight (kept at 0.2) damps chatter and costs a steady rotation nothing; the end weight makes each plan end at rest, so
# the rotation does not coast past the target beyond the horizon. Tuned on the 0.7 rad roll task tune_dual_roll07 and
# tune_dual_roll (pignn seeds 0-2, fkm seeds 0-1; never table1_*), successes pignn / fkm:
#   angular effort 0.02, end 0    (the former): 4/6 (roll07 1/3, its misses 0.86-0.95 cm at 15-21 s) / 4/4
#   angular effort 0.002, end 0                : 5/6 (roll 2/3: one diverged to 7 cm after reaching it)  / 4/4
#   angular effort 0, end 0                    : 2/6 (overshoot, sensor lost)                             / -
#   angular effort 0, end 0.05                 : 6/6 (roll07 0.80 cm, 4.4 s; roll 0.69 cm, 2.2 s)         / 4/4
# NOT shipped: those runs stopped once the tolerance had held 1 s. Under the converged protocol the suites use
# (`--stop converged`), fkm on tune_dual_roll seed 0 reached the tolerance and then drifted to 9.67 cm with it,
# against 0.88 cm with the former weights (roll07: 0.42 against 0.17 cm). So the former weights stay until the
# rate weighting is tuned under the converged protocol.
# docs/control.md, the two-arm MPC's angular weights.
horizon: 10                  # steps of dt_s: 1 s look-ahead
dt_s: 0.1                    # the 10 Hz loop period
keypoint_weight: 1.0
terminal_weight: 5.0
effort_weight: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02]  # the former weights: see the note above on why 0 on ω is not shipped
rate_weight: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
end_twist_weight: [0.0]                              # 0 = no end term; [0,0,0,0.05,0.05,0.05] is the rate-weighted setting
twist_max: [0.08, 0.08, 0.08, 0.6, 0.6, 0.6]     # m/s, rad/s
accel_max: [0.4, 0.4, 0.4, 3.0, 3.0, 3.0]       # m/s^2, rad/s^2
# Per-arm TCP box (table frame, m). Bases at (-0.60, 0.30) and (0.60, 0.30); the separating plane (x = 0 here) and
# the base keep-out below cut each arm's share out of it. Tasks may override the boxes (DualControlTarget).
workspace_min_m: [[-0.55, -0.20, 0.0], [-0.55, -0.20, 0.0]]
workspace_max_m: [[0.55, 0.80, 0.70], [0.55, 0.80, 0.70]]
min_height_m: 0.02           # both TCPs at least 2 cm above the table (the z lower bound of both boxes)
overstretch_fraction: 0.97   # gripper-to-gripper distance <= 0.97 * fiber length (half-plane along the current chord)
min_distance_m: 0.10         # ... and >= 0.10 m: the two tools keep clear of each other
cone_half_angle_rad: 0.8     # each tool axis within 46 deg of its start direction (linearised)
base_keepout_radius_m: 0.30  # both TCPs >= 0.30 m (horizontally) from both base axes, as the planar cell's 0.30 m
arm_separation_m: 0.02       # each TCP >= 2 cm on its own side of the mid-plane between the bases
cost_scale: 100.0
# QP variables: the running sums s_k of the controls (block-diagonal tracking Hessian, 984 + 912 nonzeros in P and A
# against 7260 + 2328 for the controls themselves); the same optimum (tests/test_dual_mpc.py, recorded problems).
formulation: sums
# OSQP settings chosen on QP problems recorded from the tuning tasks tune_dual_{yaw,roll,loop} (pignn and pure_physical,
# seed 0, 10 s each, 306 ticks replayed in order; never table1_*): ADMM iterations p50 / p99 with the former settings
# (rho 0.1, adaptive interval 25, scaling 10) 195 / 763 (condensed: 160 / 776); with scaling 1, rho 0.3, interval 10
# 78 / 340 (cold single solves: scaling 0 80 / 1250, scaling 2 98 / 440, rho 1 or 3 within 10 % of rho 0.3).
osqp:
  check_termination: 5
  eps_abs: 1.0e-5
  eps_rel: 1.0e-5
  max_iter: 4000
  time_limit_s: 0.02
  rho: 0.3
  adaptive_rho: true
  adaptive_rho_interval: 10
  scaling: 1

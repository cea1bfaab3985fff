# The planar "Pure physical" predictor (controllers.planar_physical.PlanarPhysicalConfig): the 3D discrete rod on the
# table at the fiber file's nominal material, rebuilt from the keypoints each tick, Jacobian by forward differences.
# Chosen on the tuning task tune_1p0_loop (not on case1..case5): docs/baselines.md.
sub: 2                       # rod nodes per marker interval
substeps: 6                  # per 0.1 s tick
dynamic: true                # with inertia
velocity_from_history: true  # starts from the keypoints' last-tick velocity (most accurate one tick ahead on the rig)
lookahead_s: 2.0             # a rollout spans twice the MPC horizon: the model is the mean rate of a 2 s constant twist
fd_step: [0.02, 0.02, 0.2]   # secant steps of a typical twist (m/s, m/s, rad/s), not infinitesimal: friction is not smooth
clip_yaw_rad: 0.0            # the cell's clip heading (+x)

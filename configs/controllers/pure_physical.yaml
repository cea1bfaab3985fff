# The planar "Pure physical" predictor (controllers.planar_physical.PlanarPhysicalConfig): the 3D discrete rod on the
# table at the fiber file's nominal material, rebuilt from the keypoints each tick, Jacobian by forward differences.
sub: 2                       # rod nodes per marker interval
substeps: 6                  # per 0.1 s tick
dynamic: true                # with inertia
velocity_from_history: true  # starts from the keypoints' last-tick velocity (most accurate against the planar rig)
lookahead_s: 0.1             # simulated span of a rollout (s)
fd_step: [0.002, 0.002, 0.02]
clip_yaw_rad: 0.0            # the cell's clip heading (+x)

# The fast planar rod ("rod_physical", controllers.planar_physical.PlanarPhysicalConfig): the same discrete rod and
# fiber → material mapping as pure_physical, but a one-tick rollout from rest (no lookahead), finer nodes and small
# finite-difference steps: what the former separate planar rod did (controllers/rod_model.py, removed when the rod was
# made one). Kept beside pure_physical by measurement on the tuning tasks (docs/baselines.md).
sub: 3                        # rod nodes per marker interval
substeps: 10                  # per 0.1 s tick
dynamic: true                 # with inertia, from rest
velocity_from_history: false  # the rod starts each prediction at rest (the fiber is quasi-static at 10 Hz)
lookahead_s: 0.1              # one tick
fd_step: [0.002, 0.002, 0.02] # forward-difference steps (m/s, m/s, rad/s)
clip_yaw_rad: 0.0             # the cell's clip heading (+x)

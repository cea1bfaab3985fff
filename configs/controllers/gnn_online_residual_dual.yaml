# The "GNN + Online Residual" baseline in the two-arm cell (controllers.config.ResidualConfig): the 3D no-physics
# predictor's Jacobian (39 x 12) corrected online by a bounded Broyden update.
# twist_scale: 6 values (vx, vy, vz m/s, wx, wy, wz rad/s) used for both arms, or 12 (arm 0's, then arm 1's), or 1;
# as the planar cell's (vx, vy, wz): makes the components commensurate in the Broyden update.
twist_scale: [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]
gain: 0.1                        # Broyden step (the planar cell's)
min_scaled_twist: 0.5            # ticks with |twist / twist_scale| below this carry no update
max_ratio: 0.3                   # |dJ|_F <= 0.3 |J|_F, as in the planar cell

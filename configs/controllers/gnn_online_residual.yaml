# The "GNN + Online Residual" baseline's online Jacobian correction (controllers.config.ResidualConfig).
twist_scale: [0.02, 0.02, 0.2]   # vx m/s, vy m/s, wz rad/s: makes the components commensurate in the Broyden update
gain: 0.1                        # Broyden step
min_scaled_twist: 0.5            # ticks with |twist / twist_scale| below this carry no update
max_ratio: 0.3                   # |dJ|_F <= 0.3 |J|_F (unbounded it drifted: case4 seed 0 error grew back to 20 cm)

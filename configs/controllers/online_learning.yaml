# The "Online learning" baseline's model source (controllers.config.OnlineLearningConfig): probe, then Broyden.
probe_twist: [0.02, 0.02, 0.2]   # vx m/s, vy m/s, wz rad/s: +amplitude for probe_ticks, then -amplitude, per component
probe_ticks: 2                   # 2 * n_u * probe_ticks = 12 ticks (1.2 s) of probing at the start
gain: 0.3                        # Broyden step after probing

# The "Online learning" baseline in the two-arm cell (controllers.config.OnlineLearningConfig): probe each of the 12
# controls in turn (+amplitude for probe_ticks ticks, then -amplitude), fit J by least squares, then Broyden.
# probe_twist: 6 values (vx, vy, vz m/s, wx, wy, wz rad/s) used for both arms, or 12 (arm 0's, then arm 1's), or 1.
probe_twist: [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]   # as the planar cell's (vx, vy, wz): 4 mm / 0.04 rad per probe
probe_ticks: 2                                  # 2 * 12 * probe_ticks = 48 ticks (4.8 s) of probing at the start
gain: 0.3                                       # Broyden step after probing

# The 10 Hz loop and its safety thresholds (coiler.loop.LoopConfig).
tick_hz: 10.0
lost_ticks_abort: 10
overstretch_stop_fraction: 0.98   # beyond the MPC's bound (0.97 L) + one tick of sideways travel at it (checked at load)
settle_s: 0.0          # the rig already settles the fiber at reset
slip_margin_m: 0.01    # gripper slip: neighbour marker farther from the TCP than the spacing + 10 mm (Table 2 trials: <= 3.7 mm)
slip_ticks: 3

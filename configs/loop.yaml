# The 10 Hz loop and its safety thresholds (coiler.loop.LoopConfig).
tick_hz: 10.0
lost_ticks_abort: 10
overstretch_stop_fraction: 0.98   # beyond the MPC's bound (0.97 L) + one tick of sideways travel at it (checked at load)
settle_s: 0.0          # the rig already settles the fiber at reset
slip_margin_m: 0.01    # gripper slip: neighbour marker farther from the TCP than the spacing + 10 mm (Table 2 trials: <= 3.7 mm)
slip_ticks: 3
# Safety policy (coiler.safety): every rule's threshold.
height_stop_m: 0.005        # planar: TCP more than 5 mm above its start height (or below it, but never under the table top)...
table_clearance_m: 0.0      # ...the stop fires as soon as the TCP is below the table top (z = 0) + this
lost_window_ticks: 20       # intermittent sensor loss: lost in more than half of the last 2 s
lost_window_fraction: 0.5
model_fault_ticks: 5        # model NaN / exception / invalid twist for 0.5 s in a row: fault stop
overrun_stop_ticks: 5       # --realtime: 5 consecutive overruns: protective stop
brake_timeout_s: 2.0        # after a stop: zero twist streamed until at rest (joint speeds < rest_speed_rad_s), at most 2 s
rest_speed_rad_s: 0.001

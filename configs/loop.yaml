# The 10 Hz loop and its safety thresholds (coiler.loop.LoopConfig).
tick_hz: 10.0
lost_ticks_abort: 10
overstretch_stop_fraction: 0.97
settle_s: 0.0          # the rig already settles the fiber at reset

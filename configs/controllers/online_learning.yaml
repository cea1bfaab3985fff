# The "Online learning" baseline's model source (controllers.config.OnlineLearningConfig): probe, then Broyden.
# Tuned on the tuning tasks tune_0p6_hook, tune_1p0_bend, tune_1p0_loop (not on case1..case5): docs/baselines.md.
probe_twist: [0.02, 0.02, 0.2]   # vx m/s, vy m/s, wz rad/s: +amplitude for probe_ticks, then -amplitude, per component
probe_ticks: 2                   # 2 * n_u * probe_ticks = 12 ticks (1.2 s) of probing at the start
gain: 0.3                        # Broyden step after probing
probe_order: [0, 2, 1]           # vx, then wz, then vy (tuning: 11/12 vs 4/6 for 0, 1, 2; sweep in docs/baselines.md)

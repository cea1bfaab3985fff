# The paper's Table 1 suite (§5.2): the five 3D target shapes of the two-arm cell x 20 seeds = 100 trials per method, on
# the untrained fiber (each table1_* task names configs/fibers/fiber_untrained_3d.yaml). `coiler trials --suite table1`.
name: table1
description: "Table 1: five 3D targets of the two-arm cell x 20 seeds on the untrained fiber (100 trials per method)"
tasks: [table1_a, table1_b, table1_c, table1_d, table1_e]
seeds: 20
# The converged-error protocol (coiler/stopping.py): a trial runs on after it holds the tolerance until its error has
# changed by less than 0.5 mm over the last 2 s (or to its time limit), so the task error is the converged one.
stop: {rule: converged, window_s: 2.0, change_m: 0.0005}

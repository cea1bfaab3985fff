# The paper's Table 2 (§5.1) on the planar cell: case1 (0.6 m fiber, a U) and case4 (1.0 m fiber, a loop) x 10 seeds,
# under the converged-error protocol (coiler/stopping.py), as the Table 1 suite: `coiler trials --suite table2`.
# (`coiler trials --tasks case1,case4` runs the same grid under the hold rule, as the table in docs/trials.md was made.)
name: table2
description: "Table 2: case1 and case4 of the planar cell x 10 seeds, converged-error protocol"
tasks: [case1, case4]
seeds: 10
stop: {rule: converged, window_s: 2.0, change_m: 0.0005}

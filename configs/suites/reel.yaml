# Winding onto a reel (issue 27) on the planar cell: the reel tasks x 20 seeds, judged by the reel rule
# (coiler/reel_metrics.py: wrap angle within 10 deg of the target held 1 s, contact >= 90 %, bend radius never below the
# fiber's minimum, no overstretch, no protective stop): `coiler trials --suite reel`.
name: reel
description: "reel_half, reel_one (1.0 m fiber) and reel_0p6_half (0.6 m) x 20 seeds, hold rule"
tasks: [reel_half, reel_one, reel_0p6_half]
seeds: 20

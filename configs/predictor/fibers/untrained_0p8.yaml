# The "untrained fiber" of `coiler eval-model` (issue 4): other stiffness, friction and length than the shipped
# training fibers — E doubled (5 GPa, outside the training randomisation 0.8-1.25x), friction 0.6 (training 0.2-0.5),
# length 0.8 m (training 0.6 m / 1.0 m). Collected with --no-randomize so every trajectory has exactly these values.
name: untrained_0p8
length_m: 0.8
diameter_m: 0.001
youngs_modulus_pa: 5.0e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.6
damping_ratio: 1.0
n_markers: 13
marker_diameter_m: 0.008

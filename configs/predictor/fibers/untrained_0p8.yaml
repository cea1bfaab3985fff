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
# Minimum bend radius: 20 mm = 20 x the 1 mm coated diameter, the usual rule for a fiber under tension (10 x when
# unloaded), as while it is wound; it lies between the test radii of bend-insensitive fiber (ITU-T G.657.A1: 10-15 mm)
# and standard single-mode fiber's (G.652.D: 30 mm). A vendor's figure replaces it for a real fiber.
min_bend_radius_m: 0.020

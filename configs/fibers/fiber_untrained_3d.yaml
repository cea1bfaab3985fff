# The untrained fiber of the two-arm (3D) suite, Table 1 (issue 12): the 0.6 m, 1 mm fiber's length, diameter, density
# and markers (so a 3D predictor trained on fiber_0p6 fits its keypoint spacing), but a material outside the training
# randomisation of fiber_0p6 (its ranges: E 2.5625 GPa x 32/41-50/41 = 2.0-3.125 GPa, friction 0.35 x 4/7-10/7 = 0.2-0.5,
# damping ratio 1.05 x 2/3-4/3 = 0.7-1.4):
# - Young's modulus 5.0 GPa (2x; trials draw 4.5-5.5 GPa): stiffer in bending and twist (GJ scales with E);
# - friction 0.6 on the table (trials draw 0.54-0.66);
# - damping ratio 2.0 (trials draw 1.8-2.2).
# Its own randomisation is narrowed (x 0.9-1.1) so that every seeded trial stays outside the training ranges.
name: fiber_untrained_3d
length_m: 0.6
diameter_m: 0.001
youngs_modulus_pa: 5.0e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.6
damping_ratio: 2.0
n_markers: 13
marker_diameter_m: 0.008
randomization:
  friction_scale: {low: 0.9, high: 1.1}
  stiffness_scale: {low: 0.9, high: 1.1}
  damping_scale: {low: 0.9, high: 1.1}
  marker_jitter_m: 0.002
# Minimum bend radius: 20 mm = 20 x the 1 mm coated diameter, the usual rule for a fiber under tension (10 x when
# unloaded), as while it is wound; it lies between the test radii of bend-insensitive fiber (ITU-T G.657.A1: 10-15 mm)
# and standard single-mode fiber's (G.652.D: 30 mm). A vendor's figure replaces it for a real fiber.
min_bend_radius_m: 0.020

# An untrained fiber for `coiler adapt` / `coiler bench adapt` (issue 15): the paper's 1 mm optical fiber (E 2.5 GPa,
# rho 1.2 g/cm3, friction 0.3) at 0.8 m.
# - OUTSIDE: the length. The shipped planar models are trained at 0.6 m and 1.0 m; 0.8 m is within 5 % of neither, so
#   no shipped model fits it by length (`coiler run` refuses; `coiler adapt --other-length` starts from one of them).
#   Its marker spacing (13 markers: 6.7 cm) lies between theirs (5.0 and 8.3 cm).
# - the material (E, friction, damping ratio, drawn x 0.9-1.1 here) lies inside the training randomisation.
name: fiber_0p8
length_m: 0.8
diameter_m: 0.001
youngs_modulus_pa: 2.5e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.3
damping_ratio: 1.0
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

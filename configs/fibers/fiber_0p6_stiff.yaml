# An untrained fiber for `coiler adapt` / `coiler bench adapt` (issue 15): fiber_0p6 made twice as stiff, on a
# rougher table. Against the training randomisation of the shipped planar models (fiber_0p6: E 2.5625 GPa x 32/41-50/41
# = 2.0-3.125 GPa, friction 0.35 x 4/7-10/7 = 0.2-0.5, damping ratio 1.05 x 2/3-4/3 = 0.7-1.4):
# - OUTSIDE: Young's modulus 5.0 GPa (E x 2; trials draw 4.5-5.5 GPa): 1.6-2.75x the training range's top;
# - friction 0.5 is the top of the training range; trials draw 0.45-0.55, so about half of them lie above it;
# - length 0.6 m, diameter, density, markers and damping ratio (0.9-1.1) are inside (the shipped 0.6 m models fit it
#   by length, so `coiler run` picks them; only the material is new).
name: fiber_0p6_stiff
length_m: 0.6
diameter_m: 0.001
youngs_modulus_pa: 5.0e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.5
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

# An untrained fiber for `coiler adapt` / `coiler bench adapt` (issue 15): fiber_0p6 made softer, on a smoother table.
# Against the training randomisation of the shipped planar models (fiber_0p6: E 2.5625 GPa x 32/41-50/41 = 2.0-3.125 GPa,
# friction 0.35 x 4/7-10/7 = 0.2-0.5, damping ratio 1.05 x 2/3-4/3 = 0.7-1.4):
# - OUTSIDE: Young's modulus 1.5 GPa (E x 0.6; trials draw 1.35-1.65 GPa), below the training range's 2.0 GPa;
# - friction 0.2 is the bottom of the training range; trials draw 0.18-0.22, so about half of them lie below it;
# - length 0.6 m, diameter, density, markers and damping ratio (0.9-1.1) are inside.
name: fiber_0p6_soft
length_m: 0.6
diameter_m: 0.001
youngs_modulus_pa: 1.5e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.2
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

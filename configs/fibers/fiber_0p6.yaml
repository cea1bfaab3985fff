# The paper's 0.6 m, 1 mm optical fiber (§4.2): E = 2.5 GPa, rho = 1.2 g/cm3, nu = 0.38.
# The nominal E, friction and damping ratio below are the centres of the ranges the shipped models were trained on
# (E 2.0-3.125 GPa, friction 0.2-0.5, damping ratio 0.7-1.4), not the paper's values: the default randomisation is a
# scale centred on 1 (E x 32/41-50/41, friction x 4/7-10/7, damping ratio x 2/3-4/3), so the file's value is the mean of
# its seeded trials. Before, the file said E 2.5 GPa, friction 0.3, damping ratio 1.0 with scales 0.8-1.25, 2/3-5/3 and
# 0.7-1.4 (the same intervals, not centred on those values). Models that use the nominal fiber (pure_physical,
# rod_physical) now start from the centre of the trained range.
name: fiber_0p6
length_m: 0.6
diameter_m: 0.001
youngs_modulus_pa: 2.5625e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.35
damping_ratio: 1.05
n_markers: 13
marker_diameter_m: 0.008
# Minimum bend radius: 20 mm = 20 x the 1 mm coated diameter, the usual rule for a fiber under tension (10 x when
# unloaded), as while it is wound; it lies between the test radii of bend-insensitive fiber (ITU-T G.657.A1: 10-15 mm)
# and standard single-mode fiber's (G.652.D: 30 mm). A vendor's figure replaces it for a real fiber.
min_bend_radius_m: 0.020

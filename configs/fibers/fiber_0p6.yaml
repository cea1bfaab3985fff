# The paper's 0.6 m, 1 mm optical fiber (§4.2): E = 2.5 GPa, rho = 1.2 g/cm3, nu = 0.38.
name: fiber_0p6
length_m: 0.6
diameter_m: 0.001
youngs_modulus_pa: 2.5e9
density_kg_m3: 1200.0
poisson_ratio: 0.38
friction: 0.3
damping_ratio: 1.0
n_markers: 13
marker_diameter_m: 0.008

# DEFORM DLO2 (12 tracked markers, median polyline 0.915 m, both ends held by grippers) for `coiler import --fiber`.
# The source gives no measured properties: these are its INITIAL GUESSES (bending stiffness 5e-5 N·m², 0.02 kg per
# vertex: 12 vertices over the 0.915 m polyline → 0.262 kg/m), hence estimated: true. Hanging in air: no friction.
name: deform_dlo2
bending_stiffness_nm2: 5.0e-5
mass_per_length_kg_m: 0.262
friction: 0.0
estimated: true
notes: "source's initial guesses, not measurements"

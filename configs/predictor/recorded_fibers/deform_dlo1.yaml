# DEFORM DLO1 (a ~1 m cable, 13 tracked markers, both ends held by grippers) for `coiler import --fiber`.
# The source gives no measured properties: these are its INITIAL GUESSES (bending stiffness 5e-5 N·m², 0.02 kg per
# vertex: 13 vertices over the 1.037 m median polyline → 0.25 kg/m), hence estimated: true. Hanging in air: no friction.
name: deform_dlo1
bending_stiffness_nm2: 5.0e-5
mass_per_length_kg_m: 0.25
friction: 0.0
estimated: true
notes: "source's initial guesses, not measurements"

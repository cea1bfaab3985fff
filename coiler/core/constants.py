"""Physical constants shared by the rig, the rod models and the physics loss (SI units)."""

G_M_S2 = 9.81  # standard gravity (m/s²), along −z of the table frame

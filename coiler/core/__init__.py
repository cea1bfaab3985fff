"""The ground floor: shared types, interfaces (Protocols), errors, config loading, shared config models and the UR5's
kinematics (`coiler.core.ur5`).

Everything else — `sim_rig`, `perception`, `controllers` and the application in `coiler` — imports from here;
this package imports nothing above it (only numpy, pydantic and yaml), so the arrows run one way.
"""

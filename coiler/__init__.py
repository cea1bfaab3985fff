"""coiler: real-time robotic fiber coiling (PIGNN predictor + MPC) on a UR5, simulated or real."""

__version__ = "0.1.0"

"""The "pure physical" baseline model: a discrete elastic rod simulated from the perceived keypoints.

A `coiler.core.interfaces.Predictor` with no learning: the perceived keypoints are densified into a rod (3 nodes per marker
interval, inextensible, nominal material of the fiber config), laid at rest, and simulated for one tick under the twist with
the implicit planar rod of `coiler.predictor.synthetic.PlanarRodSim` (bending, table friction, damping — a different model
from the PyBullet plant). The Jacobian w.r.t. the twist is by forward differences, all n_u + 1 rollouts in one batch.

Assumptions (written down because the keypoints do not carry them): the clip holds the fiber along +x at the first
keypoint; the gripper yaw is the direction of the last keypoint interval; the rod starts each prediction at rest
(the fiber is quasi-static at 10 Hz). The densified rod is not exactly in equilibrium (the keypoint polyline has
corners), so the motion it makes under zero twist is subtracted: the prediction is the motion caused by the twist.
"""

from __future__ import annotations

import math

import numpy as np

from coiler.predictor.synthetic import PlanarRodSim, SyntheticFiber
from coiler.core.schemas import FiberConfig


class PhysicalRodPredictor:
    """history (m+1, N, 2) m → velocities (N, 2) m/s under control (3,) (vx, vy, ωz); see the module docstring."""

    m = 1

    def __init__(self, fiber: FiberConfig, dt_s: float = 0.1, sub: int = 3, substeps: int = 10, fd_step: np.ndarray | None = None) -> None:
        self.fiber = SyntheticFiber.from_config(fiber)
        self.dt_s = dt_s
        self.n_u = 3
        self.fd_step = np.array([2e-3, 2e-3, 2e-2]) if fd_step is None else np.asarray(fd_step, float)
        self._sims = {B: PlanarRodSim([self.fiber] * B, sub=sub, substeps=substeps) for B in (2, self.n_u + 2)}
        self.N = fiber.n_markers

    def _state(self, keypoints: np.ndarray, sim: PlanarRodSim) -> tuple[np.ndarray, np.ndarray]:
        kp = np.asarray(keypoints, float)[:, :2]
        seg = np.linalg.norm(np.diff(kp, axis=0), axis=1)
        s_kp = np.concatenate([[0.0], np.cumsum(seg)])
        s_kp *= sim.L / max(s_kp[-1], 1e-9)  # perceived polyline rescaled to the fiber length
        s = np.linspace(0.0, sim.L, sim.S + 1)
        pts = np.stack([np.interp(s, s_kp, kp[:, 0]), np.interp(s, s_kp, kp[:, 1])], axis=1)
        d = kp[-1] - kp[-2]
        yaw = math.atan2(d[1], d[0])
        x = np.zeros((sim.n_nodes, 2))
        x[1:-1] = pts
        x[0] = pts[0] - np.array([sim.h, 0.0])
        x[-1] = pts[-1] + sim.h * np.array([math.cos(yaw), math.sin(yaw)])
        pose = np.array([pts[-1, 0], pts[-1, 1], yaw])
        xb = np.repeat(x[None], sim.B, axis=0)
        sim._project(xb)
        return xb, np.repeat(pose[None], sim.B, axis=0)

    def _rollout(self, keypoints: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Marker velocities (B, N, 2) for each control row, minus those under zero twist."""
        controls = np.vstack([np.zeros(3), controls])
        sim = self._sims[len(controls)]
        x, pose = self._state(keypoints, sim)
        x1, _, _ = sim.step(x, np.zeros_like(x), pose, controls, self.dt_s)
        v = (x1[:, sim.marker_index] - x[:, sim.marker_index]) / self.dt_s
        return v[1:] - v[0]

    def predict(self, history: np.ndarray, control: np.ndarray) -> np.ndarray:
        return self._rollout(np.asarray(history)[-1], np.asarray(control, float).reshape(1, 3))[0]

    def jacobian(self, history: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(control, float).reshape(3)
        controls = np.vstack([u, u + np.diag(self.fd_step)])
        v = self._rollout(np.asarray(history)[-1], controls).reshape(len(controls), -1)
        J = ((v[1:] - v[0]) / self.fd_step[:, None]).T
        return v[0].reshape(self.N, 2), J

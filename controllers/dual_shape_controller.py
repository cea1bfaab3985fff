"""`DualShapeController`: the two-arm cell's shape controller — a model source + the 12-input `DualArmMPC`.

The same tick as the planar `MpcShapeController` (probe or linearise the model source at the previous control, check
it, plan; faults give the MPC's safe decelerating twist and a status naming the reason), with the dual types:
`reset(DualControlTarget)`, `step(Observation)` → `ControlDecision` with a (12,) twist (`coiler.core.types.DUAL_TWIST`).
Keypoints (N, 3) run from arm 0's gripper to arm 1's; the gripper poses come from the observation (joint states and
kinematics), the start tool axes, bases and workspace from the target.
"""

from __future__ import annotations

import numpy as np

from coiler.core.types import DualControlTarget, Observation, Pose
from controllers.config import DualMPCConfig
from controllers.dual_mpc import N_U, DualArmMPC
from controllers.jacobian_sources import JacobianSource
from controllers.mpc import MPCSolution
from controllers.shape_controller import MpcShapeController


def tool_axis(pose: Pose) -> np.ndarray:
    """(3,) the tool axis (TCP frame z) of a pose in the table frame: the third column of its rotation."""
    x, y, z, w = (float(v) for v in np.asarray(pose.quaternion_xyzw, dtype=float).reshape(4))
    n2 = x * x + y * y + z * z + w * w
    s = 2.0 / n2 if n2 > 0 else 0.0
    return np.array([s * (x * z + y * w), s * (y * z - x * w), 1.0 - s * (x * x + y * y)])


def _positions_and_axes(poses: tuple[Pose, ...]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([np.asarray(p.position_m, dtype=float).reshape(3) for p in poses]),
            np.array([tool_axis(p) for p in poses]))


class DualShapeController(MpcShapeController):
    """Model source + `DualArmMPC`. The QP is (re)built at `reset` only when the fiber length or the workspace changes."""

    def __init__(self, source: JacobianSource, mpc_config: DualMPCConfig, n_keypoints: int = 13) -> None:
        super().__init__(source, mpc_config, n_keypoints, 3, N_U)
        self._start_axes = np.zeros((2, 3))

    def reset(self, target: DualControlTarget) -> None:
        if np.shape(target.target_m) != (self.N, 3):
            raise ValueError(f"controller: target has shape {np.shape(target.target_m)}, expected {(self.N, 3)}")
        if len(target.start_grippers) != 2 or np.shape(target.base_positions_m) != (2, 3):
            raise ValueError("controller: a two-arm target needs 2 start gripper poses and base_positions_m of shape (2, 3)")
        boxes = tuple(None if b is None else np.asarray(b, dtype=float) for b in (target.workspace_min_m, target.workspace_max_m))
        key = (float(target.fiber_length_m), *(None if b is None else tuple(b.ravel()) for b in boxes))
        if self.mpc is None or key != self._mpc_key:
            self.mpc = DualArmMPC(self.mpc_config, self.N, target.fiber_length_m, *boxes)
            self._mpc_key = key
        self._start_axes = _positions_and_axes(tuple(target.start_grippers))[1]
        self.mpc.reset()
        self.source.reset()
        self.target = target

    def _plan(self, obs: Observation, keypoints: np.ndarray, f0: np.ndarray, J: np.ndarray, u_prev: np.ndarray) -> MPCSolution:
        tgt = self.target
        try:
            grippers, axes = _positions_and_axes(tuple(obs.grippers))
        except (TypeError, ValueError):
            grippers, axes = np.full((2, 3), np.nan), np.full((2, 3), np.nan)  # → the MPC's invalid-input fallback
        return self.mpc.solve(keypoints, tgt.target_m, f0, J, u_prev, u_prev, grippers, axes, self._start_axes,
                              tgt.base_positions_m, tgt.weights)

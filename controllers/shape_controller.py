"""`MpcShapeController`: the shape controller of every method in the paper's tables, in every cell (implements
`coiler.core.interfaces.Controller`).

Each tick: ask the model source for a local model Ẋ ≈ f0 + J·(u − u_ref) at the perceived history, linearised at the
control applied last tick (u_ref = u_prev), and let the `LinearizedMPC` plan the arms' twists toward the target. The
methods differ only in the `JacobianSource` (see `controllers.jacobian_sources`); an online source may ask to *probe*
instead of planning. The cell's control layout (`controllers.layout.ControlLayout`) says what the control is: one arm's
(vx, vy, ωz) in the planar cell, both arms' full twists in the two-arm cell.

What the MPC's constraints need comes from the target and the observation: the clipped end (``clip_m``), the arms' bases
(``base_positions_m``, or the one arm's ``keepout_center_m``), the start tool axes (``start_grippers``), the grippers
(`coiler.core.types.Observation`: every arm's pose ``grippers``, else arm 0's ``gripper_position_m``; arm 0's
``gripper_yaw_rad``).

Faults never raise out of `step`: a model that raises or returns non-finite numbers, or an MPC that fails, gives the MPC's
safe decelerating twist and a status naming the reason.
"""

from __future__ import annotations

import time

import numpy as np

from coiler.core.types import ControlDecision, Pose
from controllers.config import MPCConfig
from controllers.jacobian_sources import JacobianSource
from controllers.layout import ControlLayout
from controllers.mpc import LinearizedMPC, MPCSolution

_ARMS = ("no-arm", "one-arm", "two-arm")


def tool_axis(pose: Pose) -> np.ndarray:
    """(3,) the tool axis (TCP frame z) of a pose in the table frame: the third column of its rotation."""
    x, y, z, w = (float(v) for v in np.asarray(pose.quaternion_xyzw, dtype=float).reshape(4))
    n2 = x * x + y * y + z * z + w * w
    s = 2.0 / n2 if n2 > 0 else 0.0
    return np.array([s * (x * z + y * w), s * (y * z - x * w), 1.0 - s * (x * x + y * y)])


def _positions_and_axes(poses) -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) positions and (k, 3) tool axes of poses; NaN (the MPC's invalid-input fallback) if they are malformed."""
    try:
        return (np.array([np.asarray(p.position_m, dtype=float).reshape(3) for p in poses]).reshape(-1, 3),
                np.array([tool_axis(p) for p in poses]).reshape(-1, 3))
    except (TypeError, ValueError, AttributeError):
        return np.full((1, 3), np.nan), np.full((1, 3), np.nan)


class MpcShapeController:
    """Model source + linearised MPC. The QP is (re)built at `reset` only when the fiber length or workspace changes.

    layout: the control layout (None: one arm moving in ``dim`` axes with ``n_u`` components).
    """

    def __init__(self, source: JacobianSource, mpc_config: MPCConfig, n_keypoints: int, dim: int, n_u: int,
                 layout: ControlLayout | None = None) -> None:
        self.source = source
        self.mpc_config = mpc_config
        self.N, self.d, self.n_u = n_keypoints, dim, n_u
        self.layout = ControlLayout.one_arm(dim, n_u) if layout is None else layout
        self.mpc: LinearizedMPC | None = None
        self._mpc_key: tuple | None = None
        self.target = None
        self._start_axes: np.ndarray | None = None
        self._bases: np.ndarray | None = None

    @property
    def history_len(self) -> int:
        """Perceived states the model source needs (the loop keeps this many in `Observation.history_m`)."""
        return self.source.history_len

    def _box(self, box) -> np.ndarray | None:
        """A target's workspace corner as the MPC takes it: (d,) or (k, d), None: the config's."""
        if box is None:
            return None
        b = np.asarray(box, dtype=float)
        return b[: self.d] if b.ndim == 1 else b[:, : self.d]

    def reset(self, target) -> None:
        """Take a target (`coiler.core.types.ControlTarget` or `DualControlTarget`); its shape must be (N, d)."""
        if np.shape(target.target_m) != (self.N, self.d):
            raise ValueError(f"controller: target has shape {np.shape(target.target_m)}, expected {(self.N, self.d)}")
        k = self.layout.n_arms
        starts = getattr(target, "start_grippers", None)
        bases = getattr(target, "base_positions_m", None)
        if bases is None:
            bases = getattr(target, "keepout_center_m", None)
        if starts is not None and (len(starts) != k or np.shape(bases) != (k, 3)):
            raise ValueError(f"controller: a {_ARMS[k]} target needs {k} start gripper poses and base_positions_m of shape ({k}, 3)")
        lo, hi = self._box(target.workspace_min_m), self._box(target.workspace_max_m)
        key = (float(target.fiber_length_m), *(None if b is None else tuple(b.ravel()) for b in (lo, hi)))
        if self.mpc is None or key != self._mpc_key:
            self.mpc = LinearizedMPC(self.mpc_config, self.N, self.d, self.n_u, target.fiber_length_m, self.layout, lo, hi)
            self._mpc_key = key
        self._start_axes = None if starts is None else _positions_and_axes(tuple(starts))[1]
        self._bases = None if bases is None else np.asarray(bases, dtype=float)
        self.mpc.reset()
        self.source.reset()
        self.target = target

    def _plan(self, obs, keypoints: np.ndarray, f0: np.ndarray, J: np.ndarray, u_prev: np.ndarray) -> MPCSolution:
        """The MPC's plan from the local model (f0, J) linearised at u_prev."""
        tgt = self.target
        poses = tuple(getattr(obs, "grippers", ()) or ())
        if poses:  # every arm's pose (from the joint states and each arm's kinematics)
            positions, axes = _positions_and_axes(poses)
            grippers = positions[:, : self.d]
        else:  # arm 0's position alone
            grippers, axes = np.asarray(obs.gripper_position_m, dtype=float)[: self.d], None
        yaw = getattr(obs, "gripper_yaw_rad", None)  # arm 0's yaw: the yaw bound of an arm turning about the vertical alone
        return self.mpc.solve(keypoints, tgt.target_m, f0, J, u_prev, u_prev, tgt.weights, gripper_m=grippers,
                              clip_m=getattr(tgt, "clip_m", None), gripper_yaw_rad=yaw, keepout_center_m=self._bases,
                              keepout_radius_m=self.mpc_config.base_keepout_radius_m, tool_axes=axes,
                              start_axes=self._start_axes)

    def step(self, obs) -> ControlDecision:
        assert self.mpc is not None and self.target is not None, "reset() before step()"
        mpc = self.mpc
        u_prev = np.asarray(obs.previous_twist, float)
        try:
            probe = self.source.probe(obs)
        except Exception as err:  # noqa: BLE001 - a model fault must not stop the loop
            return ControlDecision(mpc.safe_twist(u_prev), f"model_error: {type(err).__name__}", {})
        if probe is not None:
            return ControlDecision(np.clip(probe, -mpc.u_max, mpc.u_max), "probing", {})
        keypoints = obs.history_m[-1]
        t0 = time.perf_counter()
        try:
            f0, J, info = self.source.linearize(obs, u_prev)
        except Exception as err:  # noqa: BLE001 - e.g. a TorchScript runtime error on odd input
            return ControlDecision(mpc.safe_twist(u_prev), f"model_error: {type(err).__name__}", {})
        t1 = time.perf_counter()
        more = {k: v for k, v in info.items() if k != "predict_ms"}  # a source's own records (e.g. online adaptation)
        if not (np.all(np.isfinite(f0)) and np.all(np.isfinite(J))):
            return ControlDecision(mpc.safe_twist(u_prev), "model_nan", {"predict_ms": (t1 - t0) * 1e3, **more})
        sol = self._plan(obs, keypoints, f0, J, u_prev)
        out = {"predict_ms": info.get("predict_ms", (t1 - t0) * 1e3), "plan_ms": sol.solve_time_s * 1e3,
               "mpc_status": sol.status.value, "iterations": sol.iterations, "cost": sol.cost, **more}
        return ControlDecision(sol.twist, "ok" if sol.ok else f"mpc_{sol.status.value}", out)

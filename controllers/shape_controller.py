"""`MpcShapeController`: the shape controller of every method in the paper's tables (implements `coiler.core.interfaces.Controller`).

Each tick: ask the model source for a local model Ẋ ≈ f0 + J·(u − u_ref) at the perceived history, linearised at the twist
applied last tick (u_ref = u_prev), and let the `LinearizedMPC` plan the gripper twist toward the target. The methods differ
only in the `JacobianSource` (see `controllers.jacobian_sources`); an online source may ask to *probe* instead of planning.

Faults never raise out of `step`: a model that raises or returns non-finite numbers, or an MPC that fails, gives the MPC's
safe decelerating twist and a status naming the reason.
"""

from __future__ import annotations

import time

import numpy as np

from coiler.core.types import ControlDecision, ControlTarget, Observation
from controllers.config import MPCConfig
from controllers.jacobian_sources import JacobianSource
from controllers.mpc import LinearizedMPC, MPCSolution


class MpcShapeController:
    """Model source + linearised MPC. The QP is (re)built at `reset` only when the fiber length or workspace changes."""

    def __init__(self, source: JacobianSource, mpc_config: MPCConfig, n_keypoints: int, dim: int, n_u: int) -> None:
        self.source = source
        self.mpc_config = mpc_config
        self.N, self.d, self.n_u = n_keypoints, dim, n_u
        self.mpc: LinearizedMPC | None = None
        self._mpc_key: tuple | None = None
        self.target: ControlTarget | None = None

    @property
    def history_len(self) -> int:
        """Perceived states the model source needs (the loop keeps this many in `Observation.history_m`)."""
        return self.source.history_len

    def reset(self, target: ControlTarget) -> None:
        if target.target_m.shape != (self.N, self.d):
            raise ValueError(f"controller: target has shape {target.target_m.shape}, expected {(self.N, self.d)}")
        key = (float(target.fiber_length_m), tuple(target.workspace_min_m), tuple(target.workspace_max_m))
        if self.mpc is None or key != self._mpc_key:
            cfg = self.mpc_config.model_copy(update={
                "workspace_min_m": [float(v) for v in target.workspace_min_m[: self.d]],
                "workspace_max_m": [float(v) for v in target.workspace_max_m[: self.d]],
            })
            self.mpc = LinearizedMPC(cfg, self.N, self.d, self.n_u, target.fiber_length_m)
            self._mpc_key = key
        self.mpc.reset()
        self.source.reset()
        self.target = target

    def _plan(self, obs: Observation, keypoints: np.ndarray, f0: np.ndarray, J: np.ndarray, u_prev: np.ndarray) -> MPCSolution:
        """The MPC's plan from the local model (f0, J) linearised at u_prev."""
        tgt = self.target
        return self.mpc.solve(keypoints, tgt.target_m, f0, J, u_prev, u_prev, tgt.weights,
                              gripper_m=obs.gripper_position_m[: self.d], clip_m=tgt.clip_m,
                              gripper_yaw_rad=obs.gripper_yaw_rad, keepout_center_m=tgt.keepout_center_m,
                              keepout_radius_m=self.mpc_config.base_keepout_radius_m)

    def step(self, obs: Observation) -> ControlDecision:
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

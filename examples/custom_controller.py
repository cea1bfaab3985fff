"""A shape controller of one's own on a shipped predictor file: a damped Gauss-Newton step on the PIGNN's Jacobian.

Not the MPC: no horizon, no QP. Each tick, v0, J = predict_with_jacobian(history, u_prev) gives the keypoint velocities
under any twist u as v0 + J (u - u_prev) (exact: the model is control-affine). Ask them to close ``gain`` per second of
the weighted error e = target - X: u = argmin |W (v0 + J (u - u_prev) - gain e)|^2 + damping |u / u_scale|^2, then clamp
the speed (uniformly, keeping the direction) and drop any outward motion near full stretch. Needs only the .pt file,
numpy, torch and coiler's plain data types (the `coiler.core.interfaces.Controller` protocol: reset / step, plus
``history_len``, the states of perceived history it needs).

Plug it into coiler's loop, beside the paper's methods on the same tasks and seeds, through the factory `make` (from the
repository root, so that ``examples`` is importable)::

    coiler run --task case1 --controller examples.custom_controller:make
    coiler trials --tasks case1 --controllers pignn,examples.custom_controller:make --seeds 3

Measured in coiler's loop (tests/test_custom_controller.py wiring, lockstep, the shipped pignn models): case1 seeds 0-2,
shape error 9.1-10.1 cm -> 0.38-0.49 cm after 10 s, below 1 cm between 6 and 8 s; case4 seed 0, 20.2 -> 0.20 cm after
30 s, below 1 cm between 14 and 16 s. (The MPC, Table 2 in docs/trials.md: 1 cm after 5.1 s / 9.2 s, task error 0.24 / 0.33 cm.)
Greedy, one step ahead: with more damping (0.01) it stalls near 2.4 cm on case1; with less (1e-4) it overshoots.
"""

from __future__ import annotations

import json
import time

import numpy as np
import torch

from coiler.core.types import ControlDecision, ControlTarget, Observation


class JacobianStepController:
    def __init__(self, model_path, gain_1_s: float = 2.0, damping: float = 1e-3, v_max_m_s: float = 0.05,
                 w_max_rad_s: float = 0.5, reach_fraction: float = 0.9):
        torch.set_num_threads(1)  # a second intra-op thread makes single predictions spike on busy cores
        self.module = torch.jit.load(str(model_path)).eval()
        meta = json.loads(self.module.metadata_json)
        if meta.get("format") != "coiler-pignn" or meta.get("format_version") != 1:
            raise ValueError(f"{model_path}: not a coiler-pignn format_version 1 model")
        self.d, self.n_u, self.history_len = int(meta["d"]), int(meta["n_u"]), int(meta["m"]) + 1
        angular = np.array([name.endswith("rad_s") for name in meta["control_names"]])
        self.u_scale = np.where(angular, w_max_rad_s, v_max_m_s)
        self.angular, self.gain, self.damping, self.reach = angular, gain_1_s, damping, reach_fraction
        self.target: ControlTarget | None = None

    def reset(self, target: ControlTarget) -> None:
        self.target = target

    def step(self, obs: Observation) -> ControlDecision:
        tgt, u_prev = self.target, np.asarray(obs.previous_twist, float)
        t0 = time.perf_counter()
        try:
            with torch.no_grad():
                v0, J = self.module.predict_with_jacobian(torch.as_tensor(obs.history_m[-self.history_len:], dtype=torch.float32),
                                                          torch.as_tensor(u_prev, dtype=torch.float32))
        except Exception as err:  # noqa: BLE001 - step never raises: stop (the motion generator decelerates)
            return ControlDecision(np.zeros(self.n_u), f"model_error: {type(err).__name__}", {})
        v0, J = v0.double().numpy().ravel(), J.double().numpy()
        t1 = time.perf_counter()
        if not (np.isfinite(v0).all() and np.isfinite(J).all()):
            return ControlDecision(np.zeros(self.n_u), "model_nan", {})
        w = np.repeat(np.sqrt(tgt.weights), self.d)
        e = (tgt.target_m - obs.history_m[-1]).ravel()
        A = w[:, None] * J
        b = w * (self.gain * e - v0 + J @ u_prev)  # want J u = gain e - (v0 - J u_prev)
        u = np.linalg.solve(A.T @ A + self.damping * np.diag(self.u_scale ** -2.0), A.T @ b)
        u /= max(1.0, np.linalg.norm(u[~self.angular]) / self.u_scale[~self.angular][0],
                 np.linalg.norm(u[self.angular]) / self.u_scale[self.angular][0])
        r = obs.gripper_position_m[: self.d] - tgt.clip_m[: self.d]  # near full stretch: no outward motion
        lin = np.flatnonzero(~self.angular)[: self.d]
        if np.linalg.norm(r) > self.reach * tgt.fiber_length_m and u[lin] @ r > 0:
            u[lin] -= (u[lin] @ r) / (r @ r) * r
        return ControlDecision(u, "ok", {"predict_ms": (t1 - t0) * 1e3, "plan_ms": (time.perf_counter() - t1) * 1e3,
                                         "rms_keypoint_error_m": float(np.linalg.norm(e) / np.sqrt(len(e) / self.d))})


def make(ctx) -> JacobianStepController:
    """coiler's controller factory (``--controller examples.custom_controller:make``): the shipped pignn model of the
    task's fiber, or the user's ``--model``. ``ctx`` is a `coiler.controller_registry.ControllerContext`."""
    from coiler.predictor import default_model_path

    return JacobianStepController(ctx.model_path or default_model_path(ctx.task.fiber.name, "pignn"))

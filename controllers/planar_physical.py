"""The planar cell's "pure physical" predictor: the 3D discrete elastic rod (`controllers.rod3d.Rod3DSim`) on the table.

The paper's "Pure physical" baseline is an accurate physical model with nominal parameters — slow, but accurate. Here
that is the 3D rod of the two-arm cell laid on the table (z = radius, gravity, the unilateral table contact with
regularised Coulomb friction of the fiber file's μ), bending + real-EA stretching at the fiber file's nominal
material, both ends clamped: the clip end along the clip heading (+x, the cell's layout), the gripper end along the
tool's yaw (from the arm's kinematics, `coiler.core.types.Observation.gripper_yaw_rad`: the planar gripper holds the
fiber end with its tool x along the end tangent). Twist is left out (an in-plane fiber whose ends rotate about z only
stays untwisted). Linearised each tick by forward differences (zero twist, the twist, 3 steps: 5 rollouts in one
batch). Nothing of the simulator is read.

Written-down assumptions (the keypoints do not carry them):
- per call the perceived keypoints are rebuilt into a rod: the clamped cubic spline (chord-length parameter) through
  the markers with the clip heading and the tool yaw as end tangents, ``sub`` nodes per marker interval; its rest
  lengths are that curve's own segment lengths (the rod starts unstretched), mass ρA per length;
- the clip end sits at the first keypoint; the TCP point is the fiber end (the last keypoint), so the twist
  (vx, vy, ωz) is that end's;
- the rebuilt rod is not exactly in equilibrium (perception noise, model ≠ plant), so its motion under zero twist is
  subtracted: the prediction is the motion the twist (and, with ``velocity_from_history``, the fiber's own velocity)
  causes;
- modes as `controllers.rod3d.Rod3DPredictor`: quasi-static (default; Newton steps of the statics with friction
  resisting each substep's motion), ``dynamic`` (with inertia, from rest), ``dynamic`` + ``velocity_from_history``
  (m = 1: the rod starts with the keypoints' velocity over the last tick). Which is most accurate against the planar
  rig is measured by `coiler bench planar-physical` (docs/baselines.md);
- ``lookahead_s``: a rollout may span more than one tick (the twist held constant), the model's velocity then being
  the mean displacement rate over it. The MPC holds its linear model over a 1 s horizon; a one-tick model of a fiber
  under friction sees almost no effect of a rotation (the bent zone grows over many ticks), so the MPC spent ωz as if
  free and folded the 1.0 m fiber (docs/baselines.md); the shipped setting is a 2 s rollout with secant
  finite-difference steps of a typical twist (chosen on a tuning task: 0.5 s 0/4, 1 s 2/4, 2 s 4/4).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field
from scipy.interpolate import CubicSpline

from coiler.core.config import StrictModel
from coiler.core.schemas import FiberConfig
from coiler.core.types import Observation
from controllers.jacobian_sources import PredictorSource
from controllers.rod3d import Rod3DParams, Rod3DSim, RodState


class PlanarPhysicalConfig(StrictModel):
    """Settings of the planar ``pure_physical`` predictor (configs/controllers/pure_physical.yaml); the material is the
    fiber file's nominal one, never a setting here."""

    sub: int = Field(default=2, ge=1, le=6, description="rod nodes per marker interval, [1, 6]")
    substeps: int = Field(default=6, ge=1, le=100, description="linearly implicit substeps per 0.1 s tick, [1, 100]")
    dynamic: bool = Field(default=True, description="the rod with inertia (true) or quasi-static (false)")
    velocity_from_history: bool = Field(default=True, description="with dynamic: start from the keypoints' last-tick velocity")
    lookahead_s: float = Field(default=2.0, ge=0.1, le=2.0, description="simulated span of a rollout (s), [0.1, 2]; "
                               "the model's velocity is the mean displacement rate over it (the MPC holds the model "
                               "for its 1 s horizon)")
    fd_step: list[float] = Field(default=[0.02, 0.02, 0.2], min_length=3, max_length=3,
                                 description="forward-difference steps (vx, vy m/s, wz rad/s), each > 0: secant steps of a "
                                 "typical twist (the friction response is not smooth, an infinitesimal step sees sticking)")
    clip_yaw_rad: float = Field(default=0.0, ge=-3.1416, le=3.1416, description="the clip's heading (rad): the cell's layout")

    def build(self, fiber: FiberConfig, dt_s: float) -> PlanarPhysicalPredictor:
        if min(self.fd_step) <= 0.0:
            raise ValueError("fd_step: every step must be > 0")
        return PlanarPhysicalPredictor(fiber, dt_s=dt_s, sub=self.sub, substeps=self.substeps, dynamic=self.dynamic,
                                       velocity_from_history=self.velocity_from_history and self.dynamic,
                                       clip_yaw_rad=self.clip_yaw_rad, fd_step=np.asarray(self.fd_step),
                                       lookahead_s=max(self.lookahead_s, dt_s))


class PlanarPhysicalPredictor:
    """history (m+1, N, 2) m → velocities (N, 2) m/s under control (3,) (vx, vy m/s, ωz rad/s); see the module docstring.

    The tool yaw (rad, table frame) is given each tick by `set_gripper_yaw` or the ``gripper_yaw_rad`` keyword.
    """

    d = 2
    n_u = 3

    def __init__(self, fiber: FiberConfig, dt_s: float = 0.1, sub: int = 2, substeps: int = 6, dynamic: bool = False,
                 velocity_from_history: bool = False, clip_yaw_rad: float = 0.0, fd_step: np.ndarray | None = None,
                 params: Rod3DParams | None = None, max_history_speed_m_s: float = 1.0, lookahead_s: float | None = None) -> None:
        if velocity_from_history and not dynamic:
            raise ValueError("PlanarPhysicalPredictor: velocity_from_history needs dynamic=True")
        if sub < 1 or substeps < 1:
            raise ValueError(f"PlanarPhysicalPredictor: sub and substeps must be >= 1, got {sub}, {substeps}")
        self.fiber = fiber
        self.params = params or Rod3DParams.from_config(fiber)
        self.dt_s = float(dt_s)
        self.sub, self.substeps = int(sub), int(substeps)
        self.dynamic, self.velocity_from_history = bool(dynamic), bool(velocity_from_history)
        self.m = 1 if velocity_from_history else 0
        self.clip_tangent = np.array([math.cos(clip_yaw_rad), math.sin(clip_yaw_rad)])
        self.fd_step = np.array([2e-3, 2e-3, 2e-2]) if fd_step is None else np.asarray(fd_step, float).reshape(3)
        self.max_history_speed_m_s = float(max_history_speed_m_s)  # faster keypoints (perception jumps) are scaled down
        self.N = fiber.n_markers
        # simulated span of one rollout (s): the velocity is its mean displacement rate (default one tick)
        self.lookahead_s = self.dt_s if lookahead_s is None else float(lookahead_s)
        if not self.lookahead_s >= self.dt_s:
            raise ValueError(f"PlanarPhysicalPredictor: lookahead_s must be >= dt_s {self.dt_s}, got {self.lookahead_s}")
        self._yaw: float | None = None

    def reset(self) -> None:
        self._yaw = None

    def set_gripper_yaw(self, yaw_rad: float) -> None:
        """The tool's yaw about the table z (rad) at this tick, from the arm's kinematics."""
        self._yaw = float(yaw_rad)

    # ------------------------------------------------------------------------------------------------ Predictor
    def predict(self, history: np.ndarray, control: np.ndarray, gripper_yaw_rad: float | None = None) -> np.ndarray:
        return self._rollout(history, np.asarray(control, float).reshape(1, 3), gripper_yaw_rad)[0]

    def jacobian(self, history: np.ndarray, control: np.ndarray,
                 gripper_yaw_rad: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(control, float).reshape(3)
        controls = np.vstack([u, u + np.diag(self.fd_step)])
        v = self._rollout(history, controls, gripper_yaw_rad).reshape(len(controls), -1)
        J = ((v[1:] - v[0]) / self.fd_step[:, None]).T
        return v[0].reshape(self.N, 2), J

    # ------------------------------------------------------------------------------------------------ internals
    def rod_from_keypoints(self, keypoints_m: np.ndarray, yaw_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rebuilt rod on the table: padded nodes (S+3, 3), rest lengths (S,), clamp tangents (2, 3)."""
        kp = np.asarray(keypoints_m, float)[:, :2]
        if kp.shape != (self.N, 2) or not np.all(np.isfinite(kp)):
            raise ValueError(f"PlanarPhysicalPredictor: keypoints must be finite ({self.N}, 2), got {kp.shape}")
        seg = np.linalg.norm(np.diff(kp, axis=0), axis=1)
        if not np.all(seg > 1e-6):
            raise ValueError("PlanarPhysicalPredictor: two consecutive keypoints coincide")
        t0, t1 = self.clip_tangent, np.array([math.cos(yaw_rad), math.sin(yaw_rad)])
        s = np.concatenate([[0.0], np.cumsum(seg)])
        spline = CubicSpline(s, kp, bc_type=((1, t0), (1, t1)))
        frac = np.arange(self.sub) / self.sub
        s_nodes = np.concatenate([(s[:-1, None] + frac[None] * seg[:, None]).ravel(), s[-1:]])
        xy = spline(s_nodes)
        nodes = np.column_stack([xy, np.full(len(xy), self.params.radius_m)])
        rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        tan = np.array([[t0[0], t0[1], 0.0], [t1[0], t1[1], 0.0]])
        x = np.vstack([nodes[0] - rest[0] * tan[0], nodes, nodes[-1] + rest[-1] * tan[1]])
        return x, rest, tan

    def _rollout(self, history: np.ndarray, controls: np.ndarray, yaw_rad: float | None) -> np.ndarray:
        """Marker velocities (B, N, 2) for each control row, minus those under zero twist."""
        yaw = self._yaw if yaw_rad is None else float(yaw_rad)
        if yaw is None:
            raise ValueError("PlanarPhysicalPredictor: no gripper yaw (call set_gripper_yaw(yaw) or pass gripper_yaw_rad=)")
        h = np.asarray(history, float)
        kp = h[-1] if h.ndim == 3 else h
        x, rest, tan = self.rod_from_keypoints(kp, yaw)
        planar = np.vstack([np.zeros(3), controls])
        B = len(planar)
        u12 = np.zeros((B, 12))
        u12[:, 6:8], u12[:, 11] = planar[:, :2], planar[:, 2]  # arm 0 = the clip (still), arm 1 = the gripper
        v0 = np.zeros_like(x)
        if self.velocity_from_history and h.ndim == 3 and len(h) >= 2:
            vm = (h[-1, :, :2] - h[-2, :, :2]) / self.dt_s
            speed = np.linalg.norm(vm, axis=1, keepdims=True)
            vm = vm * np.minimum(1.0, self.max_history_speed_m_s / np.maximum(speed, 1e-12))
            frac = np.arange(self.sub) / self.sub
            vn = vm[:-1, None] * (1.0 - frac[None, :, None]) + vm[1:, None] * frac[None, :, None]
            v0[1:-1, :2] = np.vstack([vn.reshape(-1, 2), vm[-1:]])
        ticks = max(1, int(round(self.lookahead_s / self.dt_s)))
        sim = Rod3DSim(rest, self.params, B, substeps=self.substeps * ticks, table_z_m=0.0, twist=False, backend="numpy")
        xb = np.broadcast_to(x, (B, *x.shape)).copy()
        vb = np.broadcast_to(v0, (B, *x.shape)).copy()
        vb[0] = 0.0  # the drift row starts at rest: the fiber's own motion is part of the prediction
        state = RodState(x=xb, v=vb, grip_m=np.broadcast_to(x[[1, -2]], (B, 2, 3)).copy(),
                         tangent=np.broadcast_to(tan, (B, 2, 3)).copy(), twist_rad=np.zeros(B))
        out = sim.step(state, u12, self.lookahead_s, inertia=self.dynamic)
        idx = 1 + self.sub * np.arange(self.N)
        vel = (out.x[:, idx, :2] - xb[:, idx, :2]) / self.lookahead_s
        return vel[1:] - vel[0]


class GripperYawSource(PredictorSource):
    """`PredictorSource` for a predictor that also needs the tool yaw each tick (``set_gripper_yaw``, ``reset``)."""

    def reset(self) -> None:
        self.predictor.reset()

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        self.predictor.set_gripper_yaw(obs.gripper_yaw_rad)
        return super().linearize(obs, u_ref)

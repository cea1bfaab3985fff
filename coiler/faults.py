"""Fault injection and limit monitoring for closed-loop trials (`coiler bench faults`, tests).

Faults are injected by wrappers around the loop's interfaces (the production classes are untouched), each seeded from
the trial seed:

- ``FaultySensor`` (KeypointSensor): a dropped frame (``dropped_frames``) reports the sensor lost without seeing the
  frame; otherwise each marker drops out (``marker_dropout``: confidence 0, its last reported position held, status
  degraded) and the seen ones get Gaussian noise (``keypoint_noise_m`` per coordinate);
- ``FaultyController`` (Controller): a solve fails (``solver_failures``): the MPC's safe decelerating twist, status
  ``mpc_failed``;
- ``NanBurstPredictor`` (Predictor, inside the controller's model source): one burst of ``nan_burst_ticks`` ticks of NaN
  output, starting at a seeded tick.

``LimitMonitor`` wraps a rig and checks *every* servo command (not only a tick's last) against the robot's joint speed
limits, the task's workspace box (TCP x, y by kinematics) and the table top (TCP z < 0). `make_wrap` builds the trial
hook (`coiler.cell_setup.TrialOptions.wrap`).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from coiler.core.config import StrictModel
from coiler.core.types import ControlDecision, JointCommand, Keypoints, SensorStatus
from coiler.core.ur5 import UR5Kinematics


class FaultMix(StrictModel):
    """The standard fault mix (probabilities per tick / per marker)."""

    marker_dropout: float = Field(default=0.2, ge=0.0, le=1.0, description="probability a marker is not seen in a frame")
    keypoint_noise_m: float = Field(default=0.002, ge=0.0, le=0.1, description="extra Gaussian noise on seen keypoints, per coordinate (m)")
    dropped_frames: float = Field(default=0.1, ge=0.0, le=1.0, description="probability a frame never reaches the sensor")
    solver_failures: float = Field(default=0.02, ge=0.0, le=1.0, description="probability the MPC solve of a tick fails")
    nan_burst_ticks: int = Field(default=3, ge=0, description="length of the one NaN burst from the model (ticks)")
    nan_burst_start_ticks: tuple[int, int] = Field(default=(10, 40), description="range the burst's first tick is drawn from")


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), 7919, stream])


class FaultySensor:
    """KeypointSensor wrapper: dropped frames, marker dropout (last position held) and extra keypoint noise."""

    def __init__(self, inner, mix: FaultMix, seed: int) -> None:
        self.inner, self.mix, self.seed = inner, mix, seed
        self.reset_state()

    def reset_state(self) -> None:
        self.rng = _rng(self.seed, 1)
        self._held: np.ndarray | None = None

    def reset(self) -> None:
        self.inner.reset()
        self.reset_state()

    def step(self, frames, gripper_positions_m=None) -> Keypoints:
        drop_frame = self.rng.random() < self.mix.dropped_frames  # the draws do not depend on the outcome: a seed fixes them
        if drop_frame:
            n = self._held.shape if self._held is not None else None
            if n is None:
                kp = self.inner.step(frames, gripper_positions_m)  # the very first frame always arrives (the loop needs a shape)
            else:
                return Keypoints(np.full(n, np.nan), np.zeros(n[0]), SensorStatus.LOST, frames[0].timestamp_s)
        else:
            kp = self.inner.step(frames, gripper_positions_m)
        pos = np.array(kp.positions_m, float)
        conf = np.array(kp.confidence, float)
        dropped = self.rng.random(len(pos)) < self.mix.marker_dropout
        noise = self.rng.normal(0.0, self.mix.keypoint_noise_m, pos.shape) if self.mix.keypoint_noise_m > 0 else 0.0
        if kp.status == SensorStatus.LOST:
            return kp
        pos = np.where((conf > 0)[:, None], pos + noise, pos)
        if self._held is not None:
            pos[dropped] = self._held[dropped]
        conf[dropped] = 0.0
        self._held = pos.copy()
        status = SensorStatus.DEGRADED if dropped.any() and kp.status == SensorStatus.OK else kp.status
        return Keypoints(pos, conf, status, kp.timestamp_s)


class FaultyController:
    """Controller wrapper: a tick's MPC solve fails with probability ``solver_failures`` (safe decelerating twist)."""

    def __init__(self, inner, mix: FaultMix, seed: int) -> None:
        self.inner, self.mix, self.seed = inner, mix, seed
        self.source = inner.source
        self.rng = _rng(seed, 2)

    def reset(self, target) -> None:
        self.inner.reset(target)
        self.rng = _rng(self.seed, 2)

    def step(self, obs) -> ControlDecision:
        if self.rng.random() < self.mix.solver_failures:
            mpc = getattr(self.inner, "mpc", None)
            u = mpc.safe_twist(obs.previous_twist) if mpc is not None else np.zeros_like(obs.previous_twist)
            return ControlDecision(u, "mpc_failed", {"injected": True})
        return self.inner.step(obs)


class NanBurstPredictor:
    """Predictor wrapper: NaN output for ``length`` consecutive calls starting at call ``start`` (one call per tick)."""

    def __init__(self, inner, start: int, length: int) -> None:
        self.inner, self.start, self.length = inner, start, length
        self.m = inner.m
        self.calls = 0

    def _nan(self) -> bool:
        self.calls += 1
        return self.start <= self.calls - 1 < self.start + self.length

    def predict(self, history, control):
        out = self.inner.predict(history, control)
        return np.full_like(out, np.nan) if self._nan() else out

    def jacobian(self, history, control):
        f0, J = self.inner.jacobian(history, control)
        return (np.full_like(f0, np.nan), np.full_like(J, np.nan)) if self._nan() else (f0, J)

    def __getattr__(self, name):
        return getattr(self.inner, name)


class LimitMonitor:
    """Rig wrapper counting every servo command beyond the joint speed limits, the workspace box or under the table top
    (every arm's command, through ``kinematics``: the one of the cell's arms)."""

    def __init__(self, rig, kinematics, velocity_max_rad_s, workspace_min_m, workspace_max_m, table_top_m: float = 0.0) -> None:
        self.rig, self.kin = rig, kinematics
        self.v_max = np.asarray(velocity_max_rad_s, float)
        self.lo, self.hi = np.asarray(workspace_min_m, float), np.asarray(workspace_max_m, float)
        self.table_top_m = table_top_m
        self.counts = {"joint_speed": 0, "workspace": 0, "below_table": 0}
        self.commands = 0
        self.lowest_tcp_m = math.inf

    def command_arms(self, cmds) -> bool:
        for cmd in cmds:
            self._check(cmd)
        return self.rig.command_arms(cmds)

    def _check(self, cmd: JointCommand) -> None:
        self.commands += 1
        if np.any(np.abs(np.asarray(cmd.velocities_rad_s, float)) > self.v_max):
            self.counts["joint_speed"] += 1
        p = self.kin.tcp_pose(np.asarray(cmd.positions_rad, float))[:3, 3]
        if np.any(p[:2] < self.lo) or np.any(p[:2] > self.hi):
            self.counts["workspace"] += 1
        if p[2] < self.table_top_m:
            self.counts["below_table"] += 1
        self.lowest_tcp_m = min(self.lowest_tcp_m, float(p[2]))

    def reset(self, seed): return self.rig.reset(seed)
    def capture_views(self): return self.rig.capture_views()
    def joint_states(self): return self.rig.joint_states()
    def advance(self, dt_s): return self.rig.advance(dt_s)
    def time_s(self): return self.rig.time_s()
    def truth(self): return self.rig.truth()

    def __getattr__(self, name):
        return getattr(self.rig, name)


def make_wrap(task, mix: FaultMix | None, monitors: list):
    """The trial hook (`TrialOptions.wrap`): a LimitMonitor always; the fault wrappers when ``mix`` is given."""

    def wrap(rig, sensor, controller, seed):
        cfg = task.config
        mon = LimitMonitor(rig, UR5Kinematics(rig.robot_config), rig.robot_config.limits.velocity_max_rad_s,
                           cfg.workspace_min_m, cfg.workspace_max_m)
        monitors.append(mon)
        if mix is None:
            return mon, sensor, controller
        source = getattr(controller, "source", None)
        if mix.nan_burst_ticks > 0 and source is not None and hasattr(source, "predictor"):
            lo, hi = mix.nan_burst_start_ticks
            start = int(_rng(seed, 3).integers(lo, hi + 1))
            source.predictor = NanBurstPredictor(source.predictor, start, mix.nan_burst_ticks)
        return mon, FaultySensor(sensor, mix, seed), FaultyController(controller, mix, seed)

    return wrap

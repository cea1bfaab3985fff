"""The interfaces through which the loop's components meet (typing.Protocol, structural).

`sim_rig`, `perception` and `controllers` know nothing of each other; each implements one of these. One interface
serves every cell: a rig has 1..k arms, a sensor 1..k views, an observation k grippers (how many, and what else a
cell has, is its configuration).
Hot-path methods return a status rather than raising; raising is for set-up (build / reset).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from coiler.core.types import ControlDecision, ControlTarget, Frame, JointCommand, JointState, Keypoints, MotionStatus, Observation, Pose, Truth


@runtime_checkable
class Rig(Protocol):
    """A cell's 1..k UR5s holding the fiber and its 1..k cameras; simulated or real.

    The planar cell has one arm (holding the fiber's free end) and an overhead camera; the two-arm cell two arms (arm 0
    holds the fiber's start, arm 1 its end) and two cameras. One joint state and one joint command per arm, arm 0 first:
    `command_arms` takes every arm's command at once and accepts them together or refuses them together (False, nothing
    moves), so the arms stay in lockstep; commands outside the joint limits are refused, never clipped. `capture_views`
    renders every camera (calibration order, the overhead view first). `advance` moves time forward by dt_s (the
    simulator steps its physics at its own fixed rate, keeping a remainder; a real driver sleeps/streams). `tcp_poses`
    are the tools' poses in the table frame (what the arms' kinematics give a controller from `joint_states`).
    """

    arm_count: int

    def reset(self, seed: int) -> None: ...
    def capture_views(self) -> tuple[Frame, ...]: ...
    def joint_states(self) -> tuple[JointState, ...]: ...
    def command_arms(self, cmds: Sequence[JointCommand]) -> bool: ...
    def tcp_poses(self) -> tuple[Pose, ...]: ...
    def advance(self, dt_s: float) -> None: ...
    def time_s(self) -> float: ...


@runtime_checkable
class GroundTruth(Protocol):
    """Evaluation-only accessor to the simulator's hidden state (never handed to a controller)."""

    def truth(self) -> Truth: ...


@runtime_checkable
class KeypointSensor(Protocol):
    """Turns one tick's camera frames (1..k calibrated views) into ordered, tracked keypoints; never raises inside the loop.

    frames: one per view, in calibration order (the planar cell: its overhead camera alone); gripper_positions_m:
    optional (n_arms, 3) table-frame TCP positions from the arms' kinematics, arm 0 first: the grippers hold markers
    (the gripper hides its marker), so they anchor the sensor's fill-in of hidden markers and, with two views, the
    ordering. Returns `Keypoints` with (N, d) positions (d: the cell's dimension).
    """

    def reset(self) -> None: ...
    def step(self, frames: Sequence[Frame], gripper_positions_m: np.ndarray | None = None) -> Keypoints: ...


@runtime_checkable
class Predictor(Protocol):
    """Fiber dynamics model Ẋ = f(X(t-m:t), R(t)).

    history: (m+1, N, d) metres, oldest first; control: (n_u,) (planar: vx, vy m/s, ωz rad/s).
    `predict` returns velocities (N, d) m/s; `jacobian` returns (f0 (N, d), J (N*d, n_u)); m: states of history used
    besides the current one.
    """

    m: int

    def predict(self, history: np.ndarray, control: np.ndarray) -> np.ndarray: ...
    def jacobian(self, history: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class MotionGenerator(Protocol):
    """Twist → jerk-limited joint commands at servo rate, always within the limits, for a cell's 1..k arms.

    `reset(states)`: every arm's joint state, arm 0 first; `step(twist)`: the cell's control (n_u,) → one
    `JointCommand` per arm (`coiler.servo.OneArmMotion` gives a one-arm generator this form).

    `status`: how the last `step` went (the worst that applied); `MotionStatus.ERROR` and `STOPPED` are faults.
    """

    status: MotionStatus

    def reset(self, states: Sequence[JointState]) -> None: ...
    def step(self, twist: np.ndarray) -> tuple[JointCommand, ...]: ...


@runtime_checkable
class Controller(Protocol):
    """A shape controller: the PIGNN-MPC and every baseline implement this.

    `reset` is set-up (may raise on bad input); `step` never raises: failures give a safe (decelerating) twist and a status.
    history_len: how many perceived states (this tick's included) the controller needs in `Observation.history_m`
    (>= 2 when it uses observed keypoint velocities); the loop keeps that many.
    """

    history_len: int

    def reset(self, target: ControlTarget) -> None: ...
    def step(self, obs: Observation) -> ControlDecision: ...

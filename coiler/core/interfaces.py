"""The interfaces through which the loop's components meet (typing.Protocol, structural).

`sim_rig`, `perception` and `controllers` know nothing of each other; each implements one of these.
Hot-path methods return a status rather than raising; raising is for set-up (build / reset).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from coiler.core.types import ControlDecision, ControlTarget, Frame, JointCommand, JointState, Keypoints, MotionStatus, Observation, Pose, Truth


@runtime_checkable
class Rig(Protocol):
    """A UR5 holding the fiber's free end, a camera above the table; simulated or real.

    `advance` moves time forward by dt_s (the simulator steps its physics at its own fixed rate,
    keeping a remainder; a real driver sleeps/streams). Joint commands outside the joint limits are
    refused with a `RigError`-status, never clipped silently.
    """

    def reset(self, seed: int) -> None: ...
    def capture(self) -> Frame: ...
    def joint_state(self) -> JointState: ...
    def command(self, cmd: JointCommand) -> bool: ...
    def advance(self, dt_s: float) -> None: ...
    def time_s(self) -> float: ...


@runtime_checkable
class MultiArmRig(Protocol):
    """Several UR5s holding the fiber (the two-arm cell: arm 0 holds its start, arm 1 its end), a camera; simulated or real.

    The multi-arm form of `Rig`: one joint command, one joint state and one TCP pose per arm, arm 0 first.
    `command_arms` takes all arms' commands at once and accepts them together or refuses them together (False,
    nothing moves), so the arms stay in lockstep; the limits are `Rig`'s, per arm. `tcp_poses` are the tools' poses
    in the table frame (what the arms' kinematics give a controller from `joint_states`).
    """

    arm_count: int

    def reset(self, seed: int) -> None: ...
    def capture(self) -> Frame: ...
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
    """Turns camera frames into ordered, tracked keypoints; never raises inside the loop.

    gripper_xy_m: optional (2,) table-frame gripper position from the arm's kinematics, where the last marker is held
    (the gripper hides it); it anchors the sensor's fill-in of hidden markers.
    """

    def reset(self) -> None: ...
    def step(self, frame: Frame, gripper_xy_m: np.ndarray | None = None) -> Keypoints: ...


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
    """Twist → jerk-limited joint commands at servo rate, always within the limits.

    `status`: how the last `step` went (the worst that applied); `MotionStatus.ERROR` and `STOPPED` are faults.
    """

    status: MotionStatus

    def reset(self, state: JointState) -> None: ...
    def step(self, twist: np.ndarray) -> JointCommand: ...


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


@runtime_checkable
class MultiViewKeypointSensor(Protocol):
    """The 3D cell's keypoint sensor: the frames of several calibrated cameras of one tick → ordered 3D keypoints.

    frames: one per calibrated view, in calibration order; gripper_positions_m: optional (n_grippers, 3) table-frame TCP
    positions from the arms' kinematics (the grippers hold the fiber's ends: they anchor the ends and the ordering).
    Returns `Keypoints` with (N, 3) positions; never raises inside the loop.
    """

    def reset(self) -> None: ...
    def step(self, frames: Sequence[Frame], gripper_positions_m: np.ndarray | None = None) -> Keypoints: ...

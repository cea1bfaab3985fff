"""Plain data passed between components (rig, perception, predictor, controllers, loop).

Shapes, units and frames are part of each type's contract. SI units everywhere; the table frame has
its origin on the table surface, z up; the fiber lies in the z = 0 plane for the 2D tasks.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from coiler.core.geometry import quat_yaw


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    rgb: (H, W, 3) uint8; depth_m: (H, W) float32 metric depth along the optical axis (metres), or None;
    timestamp_s: capture time on the rig's clock (simulated or wall).
    """

    rgb: np.ndarray
    depth_m: np.ndarray | None
    timestamp_s: float


class MotionStatus(str, enum.Enum):
    """Outcome of one servo cycle of a `MotionGenerator` (the worst that applied)."""

    OK = "ok"
    SINGULAR = "singular"  # manipulability below threshold: damped, the twist is tracked only approximately
    LIMITED = "limited"  # joint velocity or position limit scaled the motion down (or a limit brake)
    FLOOR = "floor"  # the table-top hard limit overrode the command (projected onto the allowed heights, jerk not kept)
    STOPPED = "stopped"  # protective stop latched by stop()
    ERROR = "error"  # bad twist (NaN, wrong shape) or a trajectory-generator error: decelerating


PLANAR_TWIST = ("vx_m_s", "vy_m_s", "wz_rad_s")
SPATIAL_TWIST = ("vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s")


#: The two-arm cell's control u (12,): arm 0's spatial twist, then arm 1's (each of its TCP point, table frame).
DUAL_TWIST = tuple(f"arm{a}_{c}" for a in (0, 1) for c in SPATIAL_TWIST)
DUAL_N_U = len(DUAL_TWIST)


def twist_layout(dim: int) -> tuple[str, ...]:
    """The gripper twist's components (table frame) for a task of dimension ``dim``: planar (d = 2) tasks drive
    (vx, vy, ωz), spatial (d = 3) ones the full twist (v, ω). Its length is the controls' n_u."""
    if dim == 2:
        return PLANAR_TWIST
    if dim == 3:
        return SPATIAL_TWIST
    raise ValueError(f"task dimension must be 2 or 3, got {dim}")


def n_controls(dim: int) -> int:
    """n_u, the number of twist components a controller commands for a task of dimension ``dim`` (3 planar, 6 spatial)."""
    return len(twist_layout(dim))


class SensorStatus(str, enum.Enum):
    """Health of a keypoint estimate; the loop reacts to it (degraded: hold on; lost: protective stop)."""

    OK = "ok"
    DEGRADED = "degraded"
    LOST = "lost"


@dataclass(frozen=True)
class Keypoints:
    """Fiber keypoints as perceived.

    positions_m: (N, d) float64 metres, table frame, ordered from the clipped (fixed) end to the gripper;
    confidence: (N,) in [0, 1], 0 for a marker not seen in this frame (its position is then an estimate);
    status: overall health; timestamp_s: time of the frame they came from.
    """

    positions_m: np.ndarray
    confidence: np.ndarray
    status: SensorStatus
    timestamp_s: float


@dataclass(frozen=True)
class JointState:
    """UR5 joint state: positions_rad (6,), velocities_rad_s (6,), timestamp_s."""

    positions_rad: np.ndarray
    velocities_rad_s: np.ndarray
    timestamp_s: float


@dataclass(frozen=True)
class JointCommand:
    """A servo-rate joint command: target positions_rad (6,) and velocities_rad_s (6,)."""

    positions_rad: np.ndarray
    velocities_rad_s: np.ndarray


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the table frame: position_m (3,), quaternion_xyzw (4,)."""

    position_m: np.ndarray
    quaternion_xyzw: np.ndarray


@dataclass(frozen=True)
class Truth:
    """Simulator ground truth, for evaluation and dataset labels only — never given to a controller.

    keypoints_m: (13, 3) true marker centres; gripper: tool pose; fiber_nodes_m: (S+1, 3) segment joint
    positions from the clip to the gripper; time_s: simulated time; grippers: every arm's tool pose in a multi-arm
    cell (arm 0 first; ``gripper`` is arm 0's), empty in the one-arm cell.
    """

    keypoints_m: np.ndarray
    gripper: Pose
    fiber_nodes_m: np.ndarray
    time_s: float
    extra: dict = field(default_factory=dict)
    grippers: tuple[Pose, ...] = ()


@dataclass(frozen=True)
class ControlTarget:
    """What a shape controller is asked to achieve (from the task; no simulator state).

    target_m: (N, d) target keypoints; weights: (N,) cost weights; clip_m: (d,) the fixed end; fiber_length_m: clip-to-gripper
    arc length; workspace_min_m / workspace_max_m: (2,) box the gripper must stay in (table frame); keepout_center_m:
    (2,) the robot base axis, around which the gripper keeps out (its singular region), or None.
    """

    target_m: np.ndarray
    weights: np.ndarray
    clip_m: np.ndarray
    fiber_length_m: float
    workspace_min_m: np.ndarray
    workspace_max_m: np.ndarray
    keepout_center_m: np.ndarray | None = None


@dataclass(frozen=True)
class Observation:
    """What a controller sees at a tick, in every cell.

    keypoints: this tick's perceived keypoints; history_m: (m+1, N, d) perceived positions, oldest first, last = now;
    gripper_position_m: (3,) arm 0's TCP position from joint state + arm kinematics; gripper_yaw_rad: arm 0's TCP yaw
    about table z; previous_twist: (n_u,) the control commanded at the last tick (the cell's layout, e.g. `DUAL_TWIST`);
    time_s: tick time; grippers: every arm's TCP pose (table frame, arm 0 first) from the joint states and each arm's
    kinematics (`from_poses` builds an observation from these alone).
    """

    keypoints: Keypoints
    history_m: np.ndarray
    gripper_position_m: np.ndarray
    gripper_yaw_rad: float
    previous_twist: np.ndarray
    time_s: float
    grippers: tuple[Pose, ...] = ()

    @classmethod
    def from_poses(cls, keypoints: Keypoints, history_m: np.ndarray, grippers: tuple[Pose, ...], previous_twist: np.ndarray,
                   time_s: float) -> Observation:
        """The observation of k grippers given by their poses: arm 0's position and yaw (of its tool x axis about table
        z) read from the first (NaN without any)."""
        if not grippers:
            return cls(keypoints, history_m, np.full(3, np.nan), float("nan"), previous_twist, time_s, ())
        return cls(keypoints, history_m, np.asarray(grippers[0].position_m, float), quat_yaw(grippers[0].quaternion_xyzw),
                   previous_twist, time_s, tuple(grippers))


@dataclass(frozen=True)
class ControlDecision:
    """A controller's output at a tick: twist (n_u,) (planar: vx, vy m/s, wz rad/s), a status string ('ok' or the reason
    for a safe reaction), and per-stage timings / diagnostics in ``info`` (e.g. predict_ms, plan_ms, iterations, cost)."""

    twist: np.ndarray
    status: str
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DualControlTarget:
    """What the two-arm shape controller is asked to achieve (from the task and the cell's layout; no simulator state).

    target_m: (N, 3) target keypoints, table frame, ordered from arm 0's gripper to arm 1's; weights: (N,) cost weights;
    fiber_length_m: gripper-to-gripper arc length; start_grippers: both TCP poses at the start (arm 0 first; the tool
    orientation stays within a cone about each start tool axis, the TCP frame's z); base_positions_m: (2, 3) the arms'
    base axes (DH frame 0 origins, table frame), around which the TCPs keep out; workspace_min_m / workspace_max_m:
    (2, 3) per-arm TCP box (table frame; z lower bound ≥ the table), None: the MPC config's boxes.
    """

    target_m: np.ndarray
    weights: np.ndarray
    fiber_length_m: float
    start_grippers: tuple[Pose, ...]
    base_positions_m: np.ndarray
    workspace_min_m: np.ndarray | None = None
    workspace_max_m: np.ndarray | None = None

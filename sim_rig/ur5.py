"""The simulated UR5: its kinematics (URDF in PyBullet + the DH model), IK, and its drawing in the rig's world.

Frames (see `sim_rig.make_urdf`): ``base_link`` is the UR DH frame 0, placed at ``RobotConfig.base_position_m``
with yaw ``base_yaw_rad`` about table z; the flange link is DH frame 6; the TCP (the point holding the fiber's
free end) is ``RobotConfig.tcp_offset_m`` in the flange frame.

Tracking: the arm is *kinematic*. Its joint state is the commanded trajectory; it has no dynamics in the
physics world. A UR5 under ``servoj`` tracks its position stream to a fraction of a millimetre, and the fiber's
pull (millinewtons) cannot deflect it, so a dynamic arm adds nothing but cost — measured on this machine: the
URDF arm inside the stepped world costs ~0.5 ms per 240 Hz step even with its motors off, and ~1.5 ms with
velocity motors holding the commanded velocity (against ~0.5 ms for the whole 24-segment fiber), which would
put the rig far below its real-time-factor target. So:

- the URDF is loaded into a separate, never-stepped *kinematics* client: the reference for forward kinematics
  (link frames), checked against an independent DH implementation in tests/test_ur5.py;
- the TCP pose used every physics step comes from the DH model (`coiler.core.ur5.UR5Kinematics`, the same
  parameters the URDF was generated from; agreement with the URDF ~1e-7 m), and the fiber's end is clamped to it
  (`FiberChain.attach_end(-1, ...)` + `move_world_clamp`);
- the arm is drawn in the rig's world by `ArmVisual`: one static, collision-free visual body per link, posed
  from the kinematics client's link frames before each rendered frame, so it occludes markers like the real arm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from coiler.core.geometry import quat_angle, rotation_error
from coiler.core.schemas import RobotConfig
from coiler.core.types import Pose
from coiler.core.ur5 import N_JOINTS, UR5Kinematics
from sim_rig.make_urdf import LINK_NAMES, visual_boxes

URDF_PATH = Path(__file__).resolve().parent / "assets" / "ur5.urdf"
FLANGE_LINK = N_JOINTS  # the fixed flange joint follows the six revolute joints
#: Tool pointing down: flange z = −table z, flange x = table x (yaw 0).
TOOL_DOWN_XYZW = np.array([1.0, 0.0, 0.0, 0.0])


def tool_down_quaternion(yaw_rad: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a tool frame pointing down (z = −table z) whose x axis has heading ``yaw_rad``."""
    yaw = np.array(p.getQuaternionFromEuler((0.0, 0.0, yaw_rad)))
    return np.array(p.multiplyTransforms((0, 0, 0), yaw, (0, 0, 0), TOOL_DOWN_XYZW)[1])


class UR5:
    """A UR5 at its base pose in the cell: joint state, kinematics, IK. Owns one PyBullet DIRECT client."""

    def __init__(self, robot: RobotConfig, urdf_path: Path = URDF_PATH) -> None:
        self.config = robot
        self.kin_client = p.connect(p.DIRECT)
        base_q = p.getQuaternionFromEuler((0.0, 0.0, robot.base_yaw_rad))
        self.body_id = p.loadURDF(
            str(urdf_path), basePosition=robot.base_position_m, baseOrientation=base_q, useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.kin_client,
        )
        names = [p.getJointInfo(self.body_id, j, physicsClientId=self.kin_client)[1].decode()
                 for j in range(p.getNumJoints(self.body_id, physicsClientId=self.kin_client))]
        if len(names) != N_JOINTS + 1 or names[FLANGE_LINK] != "flange_fixed_joint":
            raise RuntimeError(f"{urdf_path}: unexpected joint layout {names}")
        self.lower_rad = np.array(robot.limits.position_min_rad, dtype=float)
        self.upper_rad = np.array(robot.limits.position_max_rad, dtype=float)
        self.velocity_max_rad_s = np.array(robot.limits.velocity_max_rad_s, dtype=float)
        self.tcp_offset_m = np.array(robot.tcp_offset_m, dtype=float)
        self.home_rad = np.array(robot.home_rad, dtype=float)
        self.kinematics = UR5Kinematics(robot)
        self._base = self.kinematics.base_transform
        self.q = self.home_rad.copy()
        self.qd = np.zeros(N_JOINTS)

    def close(self) -> None:
        """Disconnect the kinematics client."""
        if p.isConnected(self.kin_client):
            p.disconnect(self.kin_client)

    # -- state ------------------------------------------------------------------------------------------
    def set_joint_state(self, q_rad: np.ndarray, qd_rad_s: np.ndarray | None = None) -> None:
        """The arm is now at ``q_rad`` (6,) moving with ``qd_rad_s`` (6,) (default at rest)."""
        self.q = np.array(q_rad, dtype=float)
        self.qd = np.zeros(N_JOINTS) if qd_rad_s is None else np.array(qd_rad_s, dtype=float)

    def joint_positions(self) -> np.ndarray:
        """(6,) joint positions (rad)."""
        return self.q.copy()

    def joint_velocities(self) -> np.ndarray:
        """(6,) joint velocities (rad/s)."""
        return self.qd.copy()

    def within_limits(self, q_rad: np.ndarray) -> bool:
        """True if every joint position lies within the configured limits."""
        return bool(np.all(q_rad >= self.lower_rad) and np.all(q_rad <= self.upper_rad))

    # -- kinematics -------------------------------------------------------------------------------------
    def base_transform(self) -> np.ndarray:
        """(4, 4) pose of DH frame 0 (base_link) in the table frame."""
        return self.kinematics.base_transform.copy()

    def tcp_transform(self, q_rad: np.ndarray | None = None) -> np.ndarray:
        """(4, 4) TCP pose in the table frame at ``q_rad`` (default: now), from the DH model (float fast path)."""
        m = self.kinematics.tcp_rows(self.q if q_rad is None else q_rad)
        return np.array(m + ((0.0, 0.0, 0.0, 1.0),))

    def tcp_pose(self, q_rad: np.ndarray | None = None) -> Pose:
        """TCP pose (table frame) at ``q_rad`` (default: now)."""
        t = self.tcp_transform(q_rad)
        return Pose(position_m=t[:3, 3].copy(), quaternion_xyzw=Rotation.from_matrix(t[:3, :3]).as_quat())

    def link_frames(self, q_rad: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """URDF link frames (position (3,), quaternion xyzw (4,)) in the table frame: base_link, link_1..6, flange.

        Read from PyBullet (the kinematics client), i.e. from the URDF itself.
        """
        q = self.q if q_rad is None else np.asarray(q_rad, dtype=float)
        c = self.kin_client
        for j in range(N_JOINTS):
            p.resetJointState(self.body_id, j, float(q[j]), physicsClientId=c)
        base = p.getBasePositionAndOrientation(self.body_id, physicsClientId=c)  # the base's inertial frame
        info = p.getDynamicsInfo(self.body_id, -1, physicsClientId=c)  # inertial frame in the URDF base frame
        bp, bq = p.multiplyTransforms(base[0], base[1], *p.invertTransform(info[3], info[4]))
        frames = [(np.array(bp), np.array(bq))]
        states = p.getLinkStates(self.body_id, list(range(N_JOINTS + 1)), computeForwardKinematics=1, physicsClientId=c)
        frames += [(np.array(s[4]), np.array(s[5])) for s in states]
        return frames

    def flange_pose_urdf(self, q_rad: np.ndarray | None = None) -> Pose:
        """Flange (DH frame 6) pose from the URDF in PyBullet (the reference the DH model is tested against)."""
        pos, quat = self.link_frames(q_rad)[-1]
        return Pose(position_m=pos, quaternion_xyzw=quat)

    def jacobian(self, q_rad: np.ndarray | None = None) -> np.ndarray:
        """(6, 6) geometric Jacobian of the TCP (rows: linear m/s, angular rad/s; table frame)."""
        return self.kinematics.jacobian(self.q if q_rad is None else q_rad)

    def solve_ik(self, position_m: np.ndarray, quaternion_xyzw: np.ndarray, seed_rad: np.ndarray | None = None,
                 iterations: int = 200, tolerance_m: float = 1e-6) -> tuple[np.ndarray, float, float]:
        """Joint positions putting the TCP at ``position_m`` with orientation ``quaternion_xyzw`` (table frame).

        Damped-least-squares Newton iterations on the DH kinematics (`dls_ik`), from ``seed_rad`` (default: home
        with the pan joint turned towards the target, which keeps the elbow-up, wrist-down branch). PyBullet's
        own IK stalled at 1–2 mm on this arm (measured), so it is not used. Returns (q (6,), position error m,
        orientation error rad), both re-measured on the URDF's link frames in PyBullet; the caller decides
        what is too much.
        """
        target = np.asarray(position_m, dtype=float)
        rotation = np.array(p.getMatrixFromQuaternion(list(quaternion_xyzw))).reshape(3, 3)
        t_base = np.linalg.inv(self._base)
        p_b = t_base[:3, :3] @ target + t_base[:3, 3]  # the target in DH frame 0, for the seed's pan angle
        if seed_rad is None:
            # home with the pan turned towards the target (at home the arm reaches along base -x); then home itself
            seeds = [self.home_rad.copy(), self.home_rad.copy()]
            seeds[0][0] = _wrap(np.arctan2(p_b[1], p_b[0]) - np.pi)
        else:
            seeds = [np.asarray(seed_rad, dtype=float).copy()]
        best, best_err = None, np.inf
        for seed in seeds:
            q = dls_ik(self.kinematics, seed, target, rotation, self.lower_rad, self.upper_rad, iterations, tolerance_m)
            t = self.tcp_transform(q)
            err = float(np.linalg.norm(t[:3, 3] - target)) + 0.1 * float(np.linalg.norm(rotation_error(t[:3, :3], rotation)))
            if err < best_err:
                best, best_err = q, err
            if err < tolerance_m:
                break
        q = best
        fl = self.flange_pose_urdf(q)
        rot = np.array(p.getMatrixFromQuaternion(fl.quaternion_xyzw.tolist())).reshape(3, 3)
        got = fl.position_m + rot @ self.tcp_offset_m
        pos_err = float(np.linalg.norm(got - target))
        rot_err = quat_angle(fl.quaternion_xyzw, np.asarray(quaternion_xyzw, dtype=float))
        return q, pos_err, rot_err


class ArmVisual:
    """The arm drawn in a (rendering) PyBullet world: static, massless, collision-free bodies, one per link."""

    def __init__(self, client: int, arm: UR5) -> None:
        self.client = client
        self.arm = arm
        self.bodies: list[int] = []
        for name in ("base_link",) + LINK_NAMES + ("flange",):
            boxes = visual_boxes()[name]
            shape = p.createVisualShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(boxes),
                halfExtents=[[0.5 * s for s in size] for _, _, size, _ in boxes],
                visualFramePositions=[list(xyz) for xyz, _, _, _ in boxes],
                visualFrameOrientations=[list(p.getQuaternionFromEuler(rpy)) for _, rpy, _, _ in boxes],
                rgbaColors=[[float(v) for v in rgba.split()] for _, _, _, rgba in boxes],
                physicsClientId=client,
            )
            body = p.createMultiBody(0.0, -1, shape, physicsClientId=client)
            self.bodies.append(body)
        self.sync()

    def park_out_of_view(self) -> None:
        """Move the link bodies far below the table (drawn nowhere) until the next `sync`."""
        for body in self.bodies:
            p.resetBasePositionAndOrientation(body, [0.0, 0.0, -100.0], [0.0, 0.0, 0.0, 1.0], physicsClientId=self.client)

    def sync(self) -> None:
        """Pose the link bodies at the arm's current joint state."""
        for body, (pos, quat) in zip(self.bodies, self.arm.link_frames()):
            p.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist(), physicsClientId=self.client)


# ---------------------------------------------------------------------------------------------------- IK
def dls_ik(kinematics: UR5Kinematics, q_rad: np.ndarray, position_m: np.ndarray, rotation: np.ndarray,
           lower_rad: np.ndarray, upper_rad: np.ndarray, iterations: int = 200, tolerance_m: float = 1e-6,
           damping: float = 0.02) -> np.ndarray:
    """Damped-least-squares IK: joint positions (6,) putting the TCP at ``position_m`` with ``rotation`` (table frame).

    Newton steps on the DH kinematics (`coiler.core.ur5`), capped at 0.3 rad per joint per iteration; iterates are
    kept within the joint limits.
    """
    q = np.asarray(q_rad, dtype=float).copy()
    for _ in range(iterations):
        t, jac = kinematics.tcp_pose_and_jacobian(q)
        err = np.concatenate([position_m - t[:3, 3], rotation_error(t[:3, :3], rotation)])
        if np.linalg.norm(err[:3]) < tolerance_m and np.linalg.norm(err[3:]) < tolerance_m:
            break
        jjt = jac @ jac.T + (damping**2) * np.eye(6)
        dq = jac.T @ np.linalg.solve(jjt, err)
        scale = max(1.0, float(np.max(np.abs(dq))) / 0.3)
        q = np.clip(q + dq / scale, lower_rad, upper_rad)
    return q


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)

"""`SimRig`: the PyBullet cell — UR5 holding the fiber's free end, fiber clipped on the table, overhead camera.

Implements `coiler.core.interfaces.Rig` with one arm and one camera (what a controller may use) and `coiler.core.interfaces.GroundTruth` (evaluation
only). One PyBullet DIRECT client per rig; `reset(seed)` rebuilds the world from scratch, so a seed fixes
everything (fiber parameters when randomised, the initial state, and thereby every later state for the same
command sequence).

Time. Physics runs at the fixed rate ``RigConfig.physics_hz`` (the fiber model's validated rate). `advance(dt)`
adds dt to the rig clock and runs every physics step whose end lies within it; the remainder carries to the next
call, so 10 Hz ticks, 500 Hz servo calls or odd dt all give the same trajectory as one long call (up to which
command was current at each step). `time_s()` is the rig clock (the sum of the advances); `joint_state()` is the
arm's exact kinematic state at that time; the fiber state (frames, `truth()`) is that of the last physics step,
at most one step earlier, and carries that step's time stamp.

Arm. Kinematic tracking of the latest accepted `JointCommand` (see `sim_rig.ur5`), modelled on UR's ``servoj``
(target reached one servo period T = 1/servo_hz after it was sent): a command received at (requested) time t_r
with the arm at q_r moves the joints linearly to q_cmd at t_r + T, then on with q̇_cmd (the next command normally
arrives first). A stream of servo-rate setpoints is thereby followed exactly, one period behind. After
``command_timeout_s`` without a new command the arm holds (a UR servo stream that stops makes the controller stop
the arm too); those steps are counted in ``stats['held_steps']``.

Refused commands (`command` returns False, nothing moves, counted in ``stats['refused_commands']`` and logged
once per kind): wrong shape, non-finite values, a position outside the joint limits, a velocity above the
joint speed limit, or a position further from the arm's current (extrapolated) position than the joint speed
limit allows within ``command_timeout_s`` — a jump the real arm could not make. Nothing is clipped silently.
"""

from __future__ import annotations

import contextlib
import logging
import math
from pathlib import Path

import numpy as np
import pybullet as p

from coiler.core.config import config_root, load
from coiler.core.errors import CoilerError
from coiler.core.geometry import rows_quat
from coiler.core.schemas import CameraConfig, FiberConfig, RobotConfig
from coiler.core.types import Frame, JointCommand, JointState, Pose, Truth
from sim_rig.camera import SimCamera
from sim_rig.clock import FixedStepClock
from sim_rig.config import RigConfig, load_rig_config
from sim_rig.fiber import FiberChain, FiberParams, nominal_params, sample_params
from sim_rig.lifecycle import RigLifecycle
from sim_rig.reel import add_reel, set_reel_visible
from sim_rig.scene import add_clip, add_table, arc_layout, polyline_layout, table_extent_m
from sim_rig.servo import ArmServo
from sim_rig.ur5 import UR5, ArmVisual, tool_down_quaternion

log = logging.getLogger(__name__)


def _config_file(name: str) -> Path:
    return config_root() / name


def load_camera_config(path: Path | str | None = None) -> CameraConfig:
    """configs/camera.yaml (or ``path``) as a `CameraConfig`."""
    return load(CameraConfig, _config_file("camera.yaml") if path is None else path)


def load_robot_config(path: Path | str | None = None) -> RobotConfig:
    """configs/robot.yaml (or ``path``) as a `RobotConfig`."""
    return load(RobotConfig, _config_file("robot.yaml") if path is None else path)


def fiber_truth_extra(fiber, params, seed: int, stats: dict) -> dict:
    """The evaluation-only extras every cell's `truth()` reports: joint gap, the seed's drawn fiber values, rig counters."""
    return {
        "max_joint_gap_m": fiber.max_joint_gap_m(),
        "seed": seed,
        "friction": params.friction,
        "stiffness_scale": params.stiffness_scale,
        "damping_scale": params.damping_scale,
        "marker_arclengths_m": np.asarray(params.marker_arclengths_m).copy(),
        **dict(stats),
    }


def _rgb255(rgba) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba[:3])


class SimRig(RigLifecycle, FixedStepClock):
    """The simulated rig. Build once (``SimRig(...)`` or `from_names`), then `reset(seed)` before each trial."""

    def __init__(self, fiber: FiberConfig, rig_config: RigConfig, camera_config: CameraConfig, robot_config: RobotConfig) -> None:
        self.fiber_config = fiber
        self.config = rig_config
        self.camera_config = camera_config
        self.robot_config = robot_config
        self.dt_s = 1.0 / rig_config.physics_hz
        self.client = p.connect(p.DIRECT)
        self.arm: UR5 | None = None
        self.arm_visual: ArmVisual | None = None
        self._table_cleared = False  # inside `cleared_table`: the arm stays parked out of view
        self.fiber: FiberChain | None = None
        self.camera: SimCamera | None = None
        self.params: FiberParams | None = None
        self.table_id = -1
        self.clip_id = -1
        self.reel_id = -1  # the reel's body (sim_rig.reel), -1 without one
        self.seed: int | None = None
        self.stats: dict[str, int] = {}
        self._warned: set[str] = set()

    # ------------------------------------------------------------------------------------------- lifecycle (`RigLifecycle`)
    @classmethod
    def _configs(cls):
        """rig, camera, robot: configs/rig.yaml, camera.yaml, robot.yaml by default."""
        return ((RigConfig, load_rig_config), (CameraConfig, load_camera_config), (RobotConfig, load_robot_config))

    def _arm_handles(self) -> list:
        return [] if self.arm is None else [self.arm]

    def _forget_arms(self) -> None:
        self.arm = None

    def reset(self, seed: int, layout_m: np.ndarray | None = None) -> None:
        """A fresh world: table, clip, fiber laid out on the table, the UR5 holding the fiber's free end.

        seed: fixes the fiber parameters (drawn from the fiber's ranges when ``RigConfig.randomize``, else
        nominal). layout_m: optional initial fiber polyline (K, 2|3), table frame, clip end first (default: the
        configured arc). The arm is put at the fiber's end by IK (tool down, tool x along the end tangent); an
        unreachable end is a `CoilerError`. The fiber then settles for ``settle_s`` with the arm still, and the
        clock restarts at 0.
        """
        c = self.client
        cfg = self.config
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt_s, numSolverIterations=cfg.solver_iterations, deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        p.setGravity(0.0, 0.0, -cfg.gravity_m_s2, physicsClientId=c)
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        fib = self.fiber_config
        self.params = sample_params(fib, rng) if cfg.randomize else nominal_params(fib)
        r = 0.5 * fib.diameter_m
        if layout_m is None:
            nodes = arc_layout(cfg, fib.length_m, r)
        else:
            nodes = polyline_layout(layout_m, fib.length_m, r)

        self.table_id = add_table(c, cfg)
        self.clip_id = add_clip(c, cfg)
        if self.arm is None:
            self.arm = UR5(self.robot_config)
        yaw = cfg.clip_yaw_rad
        self.fiber = FiberChain(
            c, fib, cfg.fiber_model, self.params, nodes, self.dt_s, fixed_start=True,
            clip_tangent=np.array([math.cos(yaw), math.sin(yaw), 0.0]),
        )
        self.fiber.match_surface_friction(self.table_id)
        self.reel_id = -1 if cfg.reel is None else add_reel(c, cfg.reel, self.params.friction / cfg.table_friction)

        end_p, end_q = self.fiber.end_pose_world()
        tangent = np.array(p.getMatrixFromQuaternion(end_q.tolist())).reshape(3, 3)[:, 2]
        tool_yaw = math.atan2(tangent[1], tangent[0]) + cfg.gripper_yaw_offset_rad
        q, pos_err, rot_err = self.arm.solve_ik(end_p, tool_down_quaternion(tool_yaw), iterations=cfg.ik_iterations,
                                                tolerance_m=0.1 * cfg.ik_tolerance_m)
        if not (pos_err <= cfg.ik_tolerance_m and rot_err <= 1e-3 and self.arm.within_limits(q)):
            raise CoilerError(
                f"reset: the fiber end at ({end_p[0]:.3f}, {end_p[1]:.3f}) m is not reachable tool-down by the UR5 at "
                f"{tuple(self.robot_config.base_position_m)} (IK error {pos_err * 1e3:.2f} mm, {math.degrees(rot_err):.2f} deg)"
            )
        self.arm.set_joint_state(q)
        # the gripper holds the end where it lies now; the clamp then follows the TCP rigidly (kinematic arm)
        t_tcp = self.arm.tcp_transform()
        t_end = np.eye(4)
        t_end[:3, :3] = np.array(p.getMatrixFromQuaternion(end_q.tolist())).reshape(3, 3)
        t_end[:3, 3] = end_p
        self._tcp_to_end = np.linalg.inv(t_tcp) @ t_end
        self._grasp_rows = tuple(tuple(float(v) for v in row) for row in self._tcp_to_end[:3])
        self.fiber.attach_end(-1, -1)
        # the fiber's driven clamp body has a collision shape but no visual, so TinyRenderer would draw it as a
        # white 1 cm sphere over the end marker: make it invisible (belongs in sim_rig.fiber._WorldClamp)
        clamp = getattr(self.fiber, "_clamp", None)
        if clamp is not None:
            p.changeVisualShape(clamp.body_id, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=c)
        self.arm_visual = ArmVisual(c, self.arm)

        if self.camera is None:  # fixed camera: its matrices and background are computed once per rig
            self.camera = SimCamera(
                c, self.camera_config, background_rgb=_rgb255(cfg.table_rgba), table_extent_m=table_extent_m(cfg),
            )
        self.servo = ArmServo(self.arm, self.robot_config.servo_hz, cfg.command_timeout_s)
        self.servo.reset(q)
        self._requested_s = 0.0
        self._steps = 0
        self.stats = {"refused_commands": 0, "held_steps": 0, "accepted_commands": 0, "physics_steps": 0}
        self._warned = set()
        # settle the freshly laid fiber with the arm still, then restart the clock
        for _ in range(int(round(cfg.settle_s / self.dt_s))):
            self._physics_step(hold=True)
        self._steps = 0
        self._requested_s = 0.0
        self.servo.cmd_t = 0.0
        self.stats["physics_steps"] = 0

    # ------------------------------------------------------------------------------------------- camera, one arm
    def capture(self) -> Frame:
        """Render the overhead camera (RGB + metric depth) of the last physics step's state, stamped with its time."""
        self._require_reset()
        if np.isfinite(self.fiber.marker_positions_m()).all():  # a blown-up fiber keeps its last drawing
            self.fiber.sync_visuals()
        if not self._table_cleared:
            self.arm_visual.sync()
        return self.camera.render(self.physics_time_s())

    @contextlib.contextmanager
    def cleared_table(self):
        """Within: the camera sees the table as it is cleared for calibration — no fiber, no markers, no arm.

        Visual only (physics untouched). Calibration images must not depend on the fiber that happens to be loaded:
        its length decides where the arm stands and which board corners the fiber and the arm hide, and so the
        estimated pose, which every later trial uses.
        """
        self._require_reset()
        self.fiber.set_visible(False)
        self._reel_visible(False)
        self.arm_visual.park_out_of_view()
        self._table_cleared = True
        try:
            yield self
        finally:
            self._table_cleared = False
            self.fiber.set_visible(True)
            self._reel_visible(True)
            self.arm_visual.sync()

    def joint_state(self) -> JointState:
        """The arm's joint positions (rad) and velocities (rad/s) at the rig clock `time_s()`."""
        self._require_reset()
        q, qd = self.servo.target(self._requested_s)
        return JointState(q, qd, self.time_s())

    def command(self, cmd: JointCommand) -> bool:
        """Accept ``cmd`` as the arm's setpoint from the current requested time, or refuse it (False)."""
        self._require_reset()
        q, qd, now_q, reason, kind = self.servo.check(cmd, self._requested_s)
        if reason is not None:
            self.stats["refused_commands"] += 1
            if kind not in self._warned:
                self._warned.add(kind)
                log.warning("rig: joint command refused: %s", reason)
            return False
        self.servo.accept(q, qd, now_q, self._requested_s)
        self.stats["accepted_commands"] += 1
        return True

    # ------------------------------------------------------------------------------------------- GroundTruth
    def truth(self) -> Truth:
        """Ground truth for evaluation: true markers (13, 3), TCP pose, fiber nodes (S+1, 3), at the last physics step."""
        self._require_reset()
        params = self.params
        return Truth(
            keypoints_m=self.fiber.marker_positions_m(),
            gripper=self.arm.tcp_pose(),
            fiber_nodes_m=self.fiber.node_positions_m(),
            time_s=self.physics_time_s(),
            extra=fiber_truth_extra(self.fiber, params, self.seed, self.stats),
        )

    def tcp_pose(self) -> Pose:
        """TCP pose in the table frame (evaluation/helpers; a controller computes it from joint state)."""
        self._require_reset()
        return self.arm.tcp_pose()

    # ------------------------------------------------------------------------------------------- Rig (one arm, one camera)
    arm_count = 1

    def capture_views(self) -> tuple[Frame, ...]:
        """`capture` as the frames of every camera (`coiler.core.interfaces.Rig`): the overhead one alone."""
        return (self.capture(),)

    def joint_states(self) -> tuple[JointState, ...]:
        """`joint_state` as every arm's joint state (`coiler.core.interfaces.Rig`)."""
        return (self.joint_state(),)

    def command_arms(self, cmds) -> bool:
        """`command` for a sequence of exactly one command (`coiler.core.interfaces.Rig`); another count is refused."""
        if len(cmds) != 1:
            self.stats["refused_commands"] += 1
            log.warning("rig: %d joint commands for 1 arm refused", len(cmds))
            return False
        return self.command(cmds[0])

    def tcp_poses(self) -> tuple[Pose, ...]:
        """`tcp_pose` as a one-element tuple (`coiler.core.interfaces.Rig`)."""
        return (self.tcp_pose(),)

    # ------------------------------------------------------------------------------------------- internals
    def _require_reset(self) -> None:
        if self.fiber is None:
            raise CoilerError("SimRig: call reset(seed) first")

    def _reel_visible(self, visible: bool) -> None:
        if self.reel_id >= 0:
            set_reel_visible(self.client, self.reel_id, self.config.reel, visible)

    def _clamp_pose(self, q: np.ndarray) -> tuple[tuple, tuple]:
        """Where the gripper holds the fiber end at joint positions ``q``: TCP pose ∘ the grasp offset (floats)."""
        return grasp_pose(self.arm.kinematics.tcp_rows(q), self._grasp_rows)

    def _physics_step(self, hold: bool = False) -> None:
        """One fixed physics step from t to t + dt: arm to its setpoint at t + dt, clamp to the TCP, fiber torques."""
        t_end = (self._steps + 1) * self.dt_s
        if hold:
            q, qd = self.servo.cmd_q, np.zeros(6)
        else:
            q, qd = self.servo.target(t_end)
            if self.servo.holding(t_end):
                self.stats["held_steps"] += 1
        self.arm.set_joint_state(q, qd)
        position, quaternion = self._clamp_pose(q)
        self.fiber.move_world_clamp(position, quaternion)
        self.fiber.apply_forces()
        p.stepSimulation(physicsClientId=self.client)
        self._steps += 1
        self.stats["physics_steps"] += 1


def grasp_pose(tcp_rows, grasp_rows) -> tuple[tuple, tuple]:
    """(position, xyzw quaternion) of the TCP pose ``tcp_rows`` ∘ the grasp offset ``grasp_rows`` (3×4 row lists, floats:
    runs every physics step)."""
    (g00, g01, g02, g03), (g10, g11, g12, g13), (g20, g21, g22, g23) = grasp_rows
    m = []
    for a0, a1, a2, a3 in tcp_rows:
        m.append((a0 * g00 + a1 * g10 + a2 * g20, a0 * g01 + a1 * g11 + a2 * g21, a0 * g02 + a1 * g12 + a2 * g22,
                  a0 * g03 + a1 * g13 + a2 * g23 + a3))
    return (m[0][3], m[1][3], m[2][3]), rows_quat(m)

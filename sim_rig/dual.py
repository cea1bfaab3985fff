"""`DualArmRig`: the two-arm PyBullet cell — two UR5s holding the fiber's two ends in the air, an overhead camera.

Implements `coiler.core.interfaces.Rig` with two arms (one joint command and one TCP pose each) and
`GroundTruth`. Layout and defaults in `sim_rig.dual_config`. Arm 0 holds the fiber's start (marker 0), arm 1 its end
(the last marker); there is no clip. The cell's cameras (`sim_rig.camera.CameraSetConfig`, configs/cameras_dual.yaml:
an overhead and an oblique colour camera) render with `capture_views()`; `capture()` is the overhead view. Both ends are clamped to their TCPs the way the planar cell clamps its driven end:
a force-limited fixed constraint to a driven clamp body that follows the TCP (`FiberChain.attach_start_world` /
`attach_end(-1, -1)`), so a fiber pulled beyond its length trails a gripper — it slips, and `truth()` and
`slipped_arms()` report it. The fiber has self-contact (non-adjacent segments collide).

Time and arms as in `sim_rig.rig.SimRig`: fixed-rate physics with a carried remainder; each arm is kinematic and
tracks its latest accepted command servoj-style (`sim_rig.servo.ArmServo`). `command_arms` is atomic: both commands
are accepted or, if either is refused (the same limits as the planar cell), neither, so the arms stay in lockstep.

Named after its cell: it models the two-arm cell physically (two arms clamping both ends, the hanging start,
self-contact, two cameras); what every simulated cell does alike is `sim_rig.lifecycle.RigLifecycle` and
`sim_rig.clock.FixedStepClock`.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator, Sequence

import numpy as np
import pybullet as p
from scipy.optimize import brentq

from coiler.core.errors import CoilerError
from coiler.core.schemas import CameraConfig, FiberConfig
from coiler.core.types import Frame, JointCommand, JointState, Pose, Truth
from sim_rig.camera import CameraSetConfig, SimCamera, load_camera_set
from sim_rig.clock import FixedStepClock
from sim_rig.contact import self_clearance_m
from sim_rig.dual_config import DualRigConfig, DualRobotConfig, load_dual_rig_config, load_dual_robot_config
from sim_rig.fiber import FiberChain, FiberParams, nominal_params, sample_params
from sim_rig.lifecycle import RigLifecycle
from sim_rig.rig import _rgb255, fiber_truth_extra, grasp_pose
from sim_rig.scene import add_table, table_extent_m
from sim_rig.servo import ArmServo
from sim_rig.ur5 import UR5, ArmVisual, tool_down_quaternion

log = logging.getLogger(__name__)


def catenary_parameter_m(length_m: float, span_m: float) -> float:
    """The catenary parameter a (m) of a chain of ``length_m`` hanging between two points ``span_m`` apart at one
    height: the root of 2 a sinh(span / 2a) = length."""
    if not 0.0 < span_m < length_m:
        raise CoilerError(f"catenary: the span {span_m:.3f} m must be in (0, fiber length {length_m:.3f} m)")
    f = lambda a: 2.0 * a * math.sinh(span_m / (2.0 * a)) - length_m  # noqa: E731
    lo = span_m / (2.0 * 700.0)  # sinh overflows beyond ~710
    return brentq(f, lo, 1e6 * length_m, xtol=1e-12)


def catenary_sag_m(length_m: float, span_m: float) -> float:
    """Depth (m) of the lowest point of that catenary below the two suspension points."""
    a = catenary_parameter_m(length_m, span_m)
    return a * (math.cosh(span_m / (2.0 * a)) - 1.0)


def catenary_points(start_m: np.ndarray, end_m: np.ndarray, length_m: float, n_points: int = 600) -> np.ndarray:
    """(n_points, 3) catenary of ``length_m`` from ``start_m`` to ``end_m`` (same height), in their vertical plane."""
    start, end = np.asarray(start_m, float), np.asarray(end_m, float)
    chord = end - start
    span = float(np.linalg.norm(chord[:2]))
    if abs(chord[2]) > 1e-9:
        raise CoilerError("catenary: the two grip points must be at one height at reset")
    a = catenary_parameter_m(length_m, span)
    x = np.linspace(-0.5 * span, 0.5 * span, n_points)
    z = a * (np.cosh(x / a) - math.cosh(0.5 * span / a))
    u = chord[:2] / span
    xy = start[:2] + (x[:, None] + 0.5 * span) * u
    return np.column_stack([xy, start[2] + z])


def touching_catenary_points(start_m: np.ndarray, end_m: np.ndarray, length_m: float, rest_z_m: float,
                             n_points: int = 600) -> np.ndarray:
    """(n_points, 3) a fiber too long to hang free between two grip points at one height: two catenary arcs of one
    parameter a down to the table (tangent to it at height ``rest_z_m``) joined by a straight stretch lying on it.

    a is the root of 2 a sinh(x_t / a) + span − 2 x_t = length with a (cosh(x_t / a) − 1) = drop (x_t: the arcs' horizontal
    extent); it exists for lengths between the free catenary that just touches and 2 drop + span (vertical arcs).
    """
    start, end = np.asarray(start_m, float), np.asarray(end_m, float)
    span = float(np.linalg.norm((end - start)[:2]))
    drop = float(start[2] - rest_z_m)
    if not length_m < 2.0 * drop + span:
        raise CoilerError(f"hanging fiber: {length_m:.3f} m is too long to hang from {drop:.3f} m over {span:.3f} m "
                          f"(at most 2 x height + span = {2.0 * drop + span:.3f} m)")

    def x_t(a: float) -> float:
        return a * math.acosh(1.0 + drop / a)

    def excess(a: float) -> float:
        xt = x_t(a)
        return 2.0 * a * math.sinh(xt / a) + span - 2.0 * xt - length_m

    a_hi = brentq(lambda a: x_t(a) - 0.5 * span, 1e-9, 1e6)  # the arcs meet: the touching free catenary
    a = brentq(excess, 1e-9 * drop, a_hi, xtol=1e-13)
    xt = x_t(a)
    u = (end - start)[:2] / span
    arc = np.linspace(0.0, xt, n_points // 3)
    z_arc = rest_z_m + a * (np.cosh((xt - arc) / a) - 1.0)  # from the grip point (x = 0) down to the touch point
    left = np.column_stack([arc, z_arc])
    flat = np.column_stack([np.linspace(xt, span - xt, n_points // 3)[1:], np.full(n_points // 3 - 1, rest_z_m)])
    right = np.column_stack([span - arc[::-1], z_arc[::-1]])[1:]
    xz = np.vstack([left, flat, right])
    return np.column_stack([start[:2] + xz[:, :1] * u, xz[:, 1]])


class DualArmRig(RigLifecycle, FixedStepClock):
    """The simulated two-arm cell. Build once (`DualArmRig(...)` or `from_names`), then `reset(seed)` per trial."""

    arm_count = 2
    _log_name = "rig_dual"

    def __init__(self, fiber: FiberConfig, rig_config: DualRigConfig, cameras: CameraSetConfig | CameraConfig,
                 robots: DualRobotConfig) -> None:
        self.fiber_config = fiber
        self.config = rig_config
        #: the cell's cameras in render order (a lone `CameraConfig` is the overhead camera alone)
        self.camera_set = cameras if isinstance(cameras, CameraSetConfig) else CameraSetConfig(cameras={"overhead": cameras})
        self.camera_names: tuple[str, ...] = tuple(self.camera_set.cameras)
        #: the overhead camera's config (what `capture()` renders)
        self.camera_config = self.camera_set.cameras["overhead"]
        self.robots = robots
        self.dt_s = 1.0 / rig_config.physics_hz
        self.client = p.connect(p.DIRECT)
        self.arms: list[UR5] = [UR5(r) for r in robots.arms]
        self.servos: list[ArmServo] = []
        self.visuals: list[ArmVisual] = []
        self.fiber: FiberChain | None = None
        self.camera: SimCamera | None = None  # the overhead one of `cameras`
        self.cameras: list[SimCamera] = []
        self.params: FiberParams | None = None
        self.seed: int | None = None
        self.stats: dict[str, int] = {}
        self._warned: set[str] = set()
        self._table_cleared = False  # inside `cleared_table`: the arms stay parked out of view

    # ------------------------------------------------------------------------------------------- lifecycle (`RigLifecycle`)
    @classmethod
    def _configs(cls):
        """rig, cameras, robots: configs/rig_dual.yaml, cameras_dual.yaml, robot_dual.yaml by default (the cameras: a
        camera-set YAML path or `CameraSetConfig`, or one `CameraConfig`: the overhead camera alone)."""
        return ((DualRigConfig, load_dual_rig_config), ((CameraSetConfig, CameraConfig), load_camera_set),
                (DualRobotConfig, load_dual_robot_config))

    def _arm_handles(self) -> list:
        return list(self.arms)

    def _forget_arms(self) -> None:
        self.arms = []

    def grip_points_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the two tools hold the fiber's ends at reset (table frame, m): arm 0's then arm 1's."""
        cfg = self.config
        cx, cy = cfg.span_center_m
        h = 0.5 * cfg.span_m
        return np.array([cx - h, cy, cfg.hold_height_m]), np.array([cx + h, cy, cfg.hold_height_m])

    def reset(self, seed: int) -> None:
        """A fresh world: table, both arms tool-down at the grip points, the fiber hanging between them as a catenary.

        seed fixes the fiber parameters (randomised from the fiber's ranges when ``randomize``). A fiber longer than the
        catenary that just touches the table starts partly lying on it (`touching_catenary_points`). Grip points the
        arms cannot reach tool-down, or a fiber too long to hang from them, are a one-line `CoilerError`. The fiber then
        settles for ``settle_s`` with the arms still, and the clock restarts at 0.
        """
        c, cfg, fib = self.client, self.config, self.fiber_config
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt_s, numSolverIterations=cfg.solver_iterations, deterministicOverlappingPairs=1,
            contactERP=cfg.contact_erp, physicsClientId=c,
        )
        p.setGravity(0.0, 0.0, -cfg.gravity_m_s2, physicsClientId=c)
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        self.params = sample_params(fib, rng) if cfg.randomize else nominal_params(fib)
        r = 0.5 * fib.diameter_m
        start, end = self.grip_points_m()
        if not cfg.span_m < fib.length_m:
            raise CoilerError(f"rig_dual: span_m {cfg.span_m:.3f} m must be shorter than the fiber ({fib.length_m:.3f} m)")
        if catenary_sag_m(fib.length_m, cfg.span_m) <= cfg.hold_height_m - r:
            layout = catenary_points(start, end, fib.length_m)
        else:  # the fiber reaches the table: part of it lies there
            layout = touching_catenary_points(start, end, fib.length_m, r)
        self.table_id = add_table(c, cfg)
        self.fiber = FiberChain(c, fib, cfg.fiber_model, self.params, layout, self.dt_s, fixed_start=False)
        self.fiber.match_surface_friction(self.table_id)
        start_p, start_q = self.fiber.start_pose_world()
        end_p, end_q = self.fiber.end_pose_world()
        # both tools down, tool x along the span pointing out of the fiber (as the planar cell's gripper: the wrist
        # stands beyond the fiber end)
        heading = math.atan2(end[1] - start[1], end[0] - start[0])
        self._grasp_rows = []
        for i, (arm, pos, quat) in enumerate(zip(self.arms, (start_p, end_p), (start_q, end_q))):
            yaw = heading + math.pi if i == 0 else heading
            q, pos_err, rot_err = arm.solve_ik(pos, tool_down_quaternion(yaw), iterations=cfg.ik_iterations,
                                               tolerance_m=0.1 * cfg.ik_tolerance_m)
            if not (pos_err <= cfg.ik_tolerance_m and rot_err <= 1e-3 and arm.within_limits(q)):
                raise CoilerError(
                    f"rig_dual: arm {i} cannot reach the grip point ({pos[0]:.3f}, {pos[1]:.3f}, {pos[2]:.3f}) m tool-down "
                    f"(IK error {pos_err * 1e3:.2f} mm, {math.degrees(rot_err):.2f} deg)"
                )
            arm.set_joint_state(q)
            t_end = np.eye(4)
            t_end[:3, :3] = np.array(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
            t_end[:3, 3] = pos
            grasp = np.linalg.inv(arm.tcp_transform()) @ t_end
            self._grasp_rows.append(tuple(tuple(float(v) for v in row) for row in grasp[:3]))
        self.fiber.attach_start_world()
        self.fiber.attach_end(-1, -1)
        self.visuals = [ArmVisual(c, arm) for arm in self.arms]
        if not self.cameras:
            self.cameras = [SimCamera(c, cam, background_rgb=_rgb255(cfg.table_rgba), table_extent_m=table_extent_m(cfg))
                            for cam in self.camera_set.cameras.values()]
            self.camera = self.cameras[self.camera_names.index("overhead")]
        self.servos = [ArmServo(arm, rob.servo_hz, cfg.command_timeout_s) for arm, rob in zip(self.arms, self.robots.arms)]
        self._requested_s = 0.0
        self._steps = 0
        self.stats = {"refused_commands": 0, "held_steps": 0, "accepted_commands": 0, "physics_steps": 0}
        self._warned = set()
        for _ in range(int(round(cfg.settle_s / self.dt_s))):
            self._physics_step(hold=True)
        self._steps = 0
        self.stats["physics_steps"] = 0

    # ------------------------------------------------------------------------------------------- Rig (two arms)
    def capture(self) -> Frame:
        """Render the overhead camera (RGB + metric depth) of the last physics step's state, both arms drawn."""
        self._sync_visuals()
        return self.camera.render(self.physics_time_s())

    def capture_views(self) -> tuple[Frame, ...]:
        """Render every camera of the set (`camera_names` order) at the last physics step's state, both arms drawn."""
        self._sync_visuals()
        t = self.physics_time_s()
        return tuple(cam.render(t) for cam in self.cameras)

    @contextlib.contextmanager
    def cleared_table(self) -> Iterator[DualArmRig]:
        """Within: the cameras see the table cleared for calibration — no fiber, no markers, no arms (visual only).

        As the planar cell's `SimRig.cleared_table`: calibration images, and so the cached poses every later trial
        uses, must not depend on the fiber that happens to be loaded or on where the arms stand.
        """
        self._require_reset()
        self.fiber.set_visible(False)
        self._table_cleared = True
        try:
            yield self
        finally:
            self._table_cleared = False
            self.fiber.set_visible(True)
            for v in self.visuals:
                v.sync()

    def _sync_visuals(self) -> None:
        self._require_reset()
        if self._table_cleared:
            for v in self.visuals:
                v.park_out_of_view()
            return
        if np.isfinite(self.fiber.marker_positions_m()).all():
            self.fiber.sync_visuals()
        for v in self.visuals:
            v.sync()

    def joint_states(self) -> tuple[JointState, ...]:
        """Each arm's joint positions (rad) and velocities (rad/s) at the rig clock, arm 0 first."""
        self._require_reset()
        out = []
        for s in self.servos:
            q, qd = s.target(self._requested_s)
            out.append(JointState(q, qd, self._requested_s))
        return tuple(out)

    def command_arms(self, cmds: Sequence[JointCommand]) -> bool:
        """One command per arm (arm 0 first), accepted together or refused together (False; nothing moves)."""
        self._require_reset()
        t = self._requested_s
        if len(cmds) != self.arm_count:
            reason, kind, checked = f"{len(cmds)} commands for {self.arm_count} arms", "count", []
        else:
            checked = [s.check(cmd, t) for s, cmd in zip(self.servos, cmds)]
            bad = [(i, r, k) for i, (_, _, _, r, k) in enumerate(checked) if r is not None]
            reason, kind = (f"arm {bad[0][0]}: {bad[0][1]}", bad[0][2]) if bad else (None, "")
        if reason is not None:
            self.stats["refused_commands"] += 1
            if kind not in self._warned:
                self._warned.add(kind)
                log.warning("rig_dual: joint commands refused: %s", reason)
            return False
        for s, (q, qd, now_q, _, _) in zip(self.servos, checked):
            s.accept(q, qd, now_q, t)
        self.stats["accepted_commands"] += 1
        return True

    def tcp_poses(self) -> tuple[Pose, ...]:
        """Each arm's TCP pose in the table frame at its current joint state (evaluation/helpers), arm 0 first."""
        self._require_reset()
        return tuple(arm.tcp_pose() for arm in self.arms)

    # ------------------------------------------------------------------------------------------- faults, truth
    def clamp_errors_m(self) -> tuple[float, float]:
        """Distance from each grip point to the fiber end it holds (m), arm 0 first: ~0 held, grows when slipping."""
        self._require_reset()
        return self.fiber.start_attachment_error_m(), self.fiber.attachment_error_m()

    def slipped_arms(self) -> tuple[int, ...]:
        """Arms whose fiber end is farther than ``slip_error_m`` from the grip point (the fiber slipped there)."""
        return tuple(i for i, e in enumerate(self.clamp_errors_m()) if not e <= self.config.slip_error_m)

    def truth(self) -> Truth:
        """Ground truth: markers (13, 3) in 3D, both TCP poses (``grippers``; ``gripper`` = arm 0's), fiber nodes."""
        self._require_reset()
        params = self.params
        poses = self.tcp_poses()
        nodes = self.fiber.node_positions_m()
        return Truth(
            keypoints_m=self.fiber.marker_positions_m(),
            gripper=poses[0],
            fiber_nodes_m=nodes,
            time_s=self.physics_time_s(),
            grippers=poses,
            extra={
                **fiber_truth_extra(self.fiber, params, self.seed, self.stats),
                "clamp_errors_m": self.clamp_errors_m(),
                "self_clearance_m": self_clearance_m(nodes, params.diameter_m),
            },
        )

    # ------------------------------------------------------------------------------------------- internals
    def _require_reset(self) -> None:
        if self.fiber is None:
            raise CoilerError("DualArmRig: call reset(seed) first")

    def _physics_step(self, hold: bool = False) -> None:
        """One physics step: both arms to their setpoints at t + dt, the clamps to the TCPs, fiber torques, step."""
        t_end = (self._steps + 1) * self.dt_s
        held = False
        for i, (arm, s) in enumerate(zip(self.arms, self.servos)):
            if hold:
                q, qd = s.cmd_q, np.zeros(6)
            else:
                q, qd = s.target(t_end)
                held = held or s.holding(t_end)
            arm.set_joint_state(q, qd)
            position, quaternion = grasp_pose(arm.kinematics.tcp_rows(q), self._grasp_rows[i])
            if i == 0:
                self.fiber.move_start_clamp(position, quaternion)
            else:
                self.fiber.move_world_clamp(position, quaternion)
        if held:
            self.stats["held_steps"] += 1
        self.fiber.apply_forces()
        p.stepSimulation(physicsClientId=self.client)
        self._steps += 1
        self.stats["physics_steps"] += 1

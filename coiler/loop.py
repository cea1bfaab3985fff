"""The fixed-rate coiling loop: sense → predict/plan → act, one tick every 1/tick_hz seconds.

Two cells share one tick (`CoilingLoop._run`): the planar one-arm cell (`CoilingLoop`) and the two-arm 3D cell
(`DualCoilingLoop`: every camera's frame → a multi-view sensor anchored by both TCPs → a 12-D control → the dual motion
generator → both arms' commands together). What differs is a handful of hooks (capture, sense, observation, streaming,
joint speeds) and the rule set (`coiler.safety.default_rules` / `dual_rules`); records, faults and braking are the same.

The loop sees only the interfaces of `coiler.core.interfaces`: a `Rig` (simulated or a real UR5 driver), a `KeypointSensor`, a
`Controller` (which owns its predictor) and a `MotionGenerator`; the gripper pose comes from the joint state through the arm's
own kinematics. Ground truth, when the rig offers it, is read at the frame's instant and only logged (evaluation); nothing
in the tick's decision depends on it.

Safety: the rules of `coiler.safety` (thresholds in configs/loop.yaml) are asked in turn every tick; the first to trip
names the stop, which ends the trial after the arm has been braked to rest with zero twist through the jerk-limited
motion generator. The loop's own reactions, each logged in the tick's ``events``:
- sensor ``lost`` (or non-finite keypoints, or a sensor that raised): the last keypoints are held and the twist is zero
  (the motion generator decelerates within its jerk limits). ``degraded``: the controller runs on the sensor's filled-in
  estimates.
- controller status other than ok: the controller has already returned a safe decelerating twist; the loop applies it. An
  invalid twist (wrong shape, non-finite) or a controller that raised gives a zero twist (``controller_bad_output``).
- overrun (tick compute above the period): counted; with the wall clock the missed deadlines are skipped (see `coiler.clock`).
- garbage collection: kept out of the ticks (`coiler.hot_path.TickGc`): the set-up's heap is frozen when the run starts,
  the automatic collector is off while it runs, and one explicit collection follows each tick's timed work.
- an exception or interrupt (SIGINT/SIGTERM) inside the loop: the arm is braked to rest, then the exception propagates.
Latency model (lockstep): the command computed from the frame at t is applied from t on; real latency is one tick at most.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from coiler.clock import LockstepClock, TickClock
from coiler.core.interfaces import Controller, GroundTruth, KeypointSensor, MotionGenerator, Rig
from coiler.core.types import (
    DUAL_N_U,
    ControlDecision,
    ControlTarget,
    DualControlTarget,
    DualObservation,
    Frame,
    JointState,
    Keypoints,
    Observation,
    Pose,
    SensorStatus,
    n_controls,
)
from coiler.hot_path import TickGc
from coiler.metrics import e_p_m2, shape_error_m
from coiler.safety import Phase, SafetyConfig, SafetyRule, TickContext, default_rules, dual_rules
from coiler.servo import ServoTick, stream_twist


class LoopConfig(SafetyConfig):
    """Loop rate, settling time and the safety thresholds (`coiler.safety.SafetyConfig`)."""

    tick_hz: float = Field(default=10.0, gt=0.0, le=1000.0, description="control rate (Hz); the paper's 10 Hz")
    settle_s: float = Field(default=0.5, ge=0.0, le=10.0, description="rig time after reset before the first tick (fiber comes to rest)")


@dataclass
class TickRecord:
    """Everything logged for one tick (SI units; timings in ms).

    timings_ms: wall time per stage (render, perceive, control, motion, physics, and the controller's own ``*_ms``);
    ``perceive_cpu``, ``decision_cpu``: this thread's CPU time over perceive, and over perceive + control (below their
    wall time when the machine ran other work meanwhile); ``gc``: the collection after the tick's work (`coiler.hot_path.TickGc`, not in compute_ms).
    """

    k: int
    time_s: float
    keypoints_m: np.ndarray
    confidence: np.ndarray
    sensor_status: str
    twist: np.ndarray
    controller_status: str
    joint_positions_rad: np.ndarray
    joint_velocities_rad_s: np.ndarray
    gripper_position_m: np.ndarray
    timings_ms: dict
    compute_ms: float
    missed_deadlines: int
    events: list = field(default_factory=list)
    truth_keypoints_m: np.ndarray | None = None
    shape_error_m: float | None = None
    e_p_m2: float | None = None
    controller_info: dict = field(default_factory=dict)
    motion_status: str = "ok"


@dataclass(frozen=True)
class StopRecord:
    """A stop that ended a trial: its kind (protective / fault), the rule and event that tripped, the reason, the tick,
    and the braking that followed (rig time streamed at zero twist, whether the arm reached rest, refused commands)."""

    kind: str
    rule: str
    event: str
    reason: str
    tick: int
    time_s: float
    brake_s: float
    at_rest: bool
    brake_refused: int = 0


@dataclass
class LoopResult:
    ticks: list[TickRecord]
    faulted: bool
    fault_reason: str
    overruns: int
    wall_time_s: float
    sim_time_s: float
    stop: StopRecord | None = None
    floor_overrides: int = 0  # servo commands the motion generator's table-top hard limit changed (braking included)


GripperPose = Callable[[np.ndarray], tuple[np.ndarray, float]]


@dataclass(frozen=True)
class GripperState:
    """A tick's gripper pose(s) from the joint state(s) through the arms' kinematics (never the simulator's state).

    One-arm cell: position_m (3,) and yaw_rad about table z. Two-arm cell: position_m (2, 3) both TCPs, arm 0 first,
    poses both TCP poses (table frame), yaw_rad arm 0's.
    """

    position_m: np.ndarray
    yaw_rad: float
    poses: tuple[Pose, ...] = ()

    @property
    def positions_m(self) -> np.ndarray | None:
        """(n_arms, 3) for the two-arm cell, None for the one-arm cell (the rules then read ``first_position_m``)."""
        p = np.asarray(self.position_m, float)
        return p if p.ndim == 2 else None

    @property
    def first_position_m(self) -> np.ndarray:
        """(3,) the (first) arm's TCP."""
        p = np.asarray(self.position_m, float)
        return p[0] if p.ndim == 2 else p


def _stacked(cmd, attr: str) -> np.ndarray:
    """A command's joint ``attr`` (6,), or (n_arms, 6) for one command per arm."""
    if isinstance(cmd, (tuple, list)):
        return np.stack([np.asarray(getattr(c, attr), float) for c in cmd])
    return np.asarray(getattr(cmd, attr), float).copy()


class CoilingLoop:
    """One trial's loop. Build with the components, then `run`."""

    def __init__(
        self,
        rig: Rig,
        sensor: KeypointSensor,
        controller: Controller,
        motion: MotionGenerator,
        gripper_pose: GripperPose,
        target: ControlTarget,
        history_len: int,
        servo_hz: float,
        config: LoopConfig,
        truth: GroundTruth | None = None,
        clock: TickClock | None = None,
        rules: list[SafetyRule] | None = None,
    ) -> None:
        self.rig, self.sensor, self.controller, self.motion = rig, sensor, controller, motion
        self.gripper_pose = gripper_pose
        self.target = target
        self.history_len = history_len
        self.config = config
        self.truth = truth
        self.period_s = 1.0 / config.tick_hz
        self.servo_steps = int(round(servo_hz * self.period_s))
        if abs(self.servo_steps - servo_hz * self.period_s) > 1e-6:
            raise ValueError(f"servo rate {servo_hz} Hz is not a whole multiple of the tick rate {config.tick_hz} Hz")
        self.servo_dt_s = 1.0 / servo_hz
        self.clock = clock or LockstepClock(self.period_s)
        self.rules = rules if rules is not None else self._default_rules(getattr(self.clock, "realtime", False))
        self.n_u = self._n_controls()
        self._gc = TickGc()

    # -------------------------------------------------------------------------------- the cell's side (hooks)
    # The one-arm cell here; `DualCoilingLoop` overrides them for the two-arm cell. The tick itself (`_run`) is shared.
    def _default_rules(self, realtime: bool) -> list[SafetyRule]:
        return default_rules(self.config, self.target, realtime)

    def _n_controls(self) -> int:
        return n_controls(self.target.target_m.shape[1])  # planar: vx, vy, wz

    def _reset_cell(self) -> None:
        """Sensor, controller and motion generator reset for a trial (after the rig settled)."""
        self.sensor.reset()
        self.controller.reset(self.target)
        self.motion.reset(self.rig.joint_state())

    def _grippers(self) -> GripperState:
        """This tick's gripper pose(s) from the joint state through the arms' kinematics."""
        g_pos, g_yaw = self.gripper_pose(self.rig.joint_state().positions_rad)
        return GripperState(g_pos, g_yaw)

    def _capture(self):
        """This tick's camera frame(s)."""
        return self.rig.capture()

    def _sensor_step(self, frames, grippers: GripperState) -> Keypoints:
        return self.sensor.step(frames, grippers.position_m[:2])

    def _observation(self, kp: Keypoints, history: np.ndarray, grippers: GripperState, twist_prev: np.ndarray, t: float) -> Observation:
        return Observation(kp, history, grippers.position_m, grippers.yaw_rad, twist_prev, t)

    def _stream(self, twist: np.ndarray) -> ServoTick:
        return stream_twist(self.rig, self.motion, twist, self.servo_steps, self.servo_dt_s)

    def _joint_speeds(self, last=None) -> np.ndarray:
        """Every joint's speed (rad/s): of the last streamed command(s), or (None) the rig's joint state."""
        if last is None:
            return np.asarray(self.rig.joint_state().velocities_rad_s, float)
        return np.asarray(last.velocities_rad_s, float)

    def _frame_time_s(self, frames) -> float:
        return frames.timestamp_s

    # -------------------------------------------------------------------------------- the shared tick
    def _sense(self, frames, grippers: GripperState) -> Keypoints:
        """The sensor's keypoints; a sensor that raises (against its contract) counts as lost for this tick."""
        try:
            return self._sensor_step(frames, grippers)
        except Exception:  # noqa: BLE001 - the loop must go on to a safe stop
            n, d = self.target.target_m.shape
            return Keypoints(np.full((n, d), np.nan), np.zeros(n), SensorStatus.LOST, self._frame_time_s(frames))

    def _decide(self, obs: Observation) -> ControlDecision:
        """The controller's decision; a controller that raises (against its contract) gives no twist and a status."""
        try:
            return self.controller.step(obs)
        except Exception as err:  # noqa: BLE001 - the loop must go on to a safe stop
            return ControlDecision(np.full(self.n_u, np.nan), f"controller_error: {type(err).__name__}", {})

    def _ask(self, phase: Phase, ctx: TickContext, events: list[str], tripped: tuple | None) -> tuple | None:
        """Ask the phase's rules; log their events; the first trip (rule, verdict) stays the one that names the stop."""
        for rule in self.rules:
            if rule.phase is not phase:
                continue
            verdict = rule.check(ctx)
            if verdict is None:
                continue
            events.append(verdict.event)
            if verdict.stop is not None and tripped is None:
                tripped = (rule, verdict)
        return tripped

    def brake(self) -> tuple[float, bool, int]:
        """Stream zero twist until the commanded joint speeds are below the rest speed (at most ``brake_timeout_s``).

        Returns (rig time streamed s, at rest?, refused commands). Used after a stop and on an exception or interrupt.
        """
        zero = np.zeros(self.n_u)
        streamed, refused = 0.0, 0
        qd = self._joint_speeds()
        while float(np.max(np.abs(qd))) >= self.config.rest_speed_rad_s:
            if streamed >= self.config.brake_timeout_s - 1e-9:
                return streamed, False, refused
            tick = self._stream(zero)
            streamed += self.period_s
            refused += tick.refused
            self.clock.plant_time(tick.rig_ms / 1e3)
            self.clock.wait_next(tick.motion_ms / 1e3)
            qd = self._joint_speeds(tick.last) if tick.last is not None else np.zeros(6)
        return streamed, True, refused

    def _brake_quietly(self) -> None:
        """Best-effort brake while an exception is propagating (its own failure must not hide the first one)."""
        try:
            self.brake()
        except BaseException:  # noqa: BLE001
            pass

    def run(self, duration_s: float, stop_when: Callable[[list[TickRecord]], bool] | None = None,
            on_tick: Callable[[TickRecord, Frame], None] | None = None) -> LoopResult:
        """Run ticks until ``duration_s`` of rig time, a stop, or ``stop_when(ticks)`` is true.

        ``on_tick(record, frame)`` after each tick: ``frame`` is the camera frame the tick perceived (the one its
        keypoints came from), so a caller draws on it without rendering again. An exception or interrupt
        (KeyboardInterrupt, a signal turned into an exception) brakes the arm and propagates.
        """
        if self.config.settle_s > 0:
            self.rig.advance(self.config.settle_s)
        self._reset_cell()
        for rule in self.rules:
            rule.reset()
        self._ticks: list[TickRecord] = []
        self._overruns = 0
        self._t_start = self.rig.time_s()
        self._wall0 = time.perf_counter()
        self._gc.start()
        try:
            return self._run(duration_s, stop_when, on_tick)
        except BaseException:
            self._brake_quietly()
            raise
        finally:
            self._gc.stop()

    def _run(self, duration_s: float, stop_when, on_tick) -> LoopResult:
        history: deque[np.ndarray] = deque(maxlen=self.history_len)
        ticks = self._ticks
        stop: StopRecord | None = None
        twist_prev = np.zeros(self.n_u)
        n_ticks = int(round(duration_s * self.config.tick_hz))
        self.clock.start()
        for k in range(n_ticks):
            events: list[str] = []
            t = round(k * self.period_s, 9)  # the fixed tick grid (drift-free; the rig clock agrees to float round-off)
            grippers = self._grippers()
            t_truth = time.perf_counter()
            truth = self.truth.truth() if self.truth is not None else None  # the frame's instant; evaluation only, untimed
            c0 = time.perf_counter()
            frame = self._capture()
            c1, cpu1 = time.perf_counter(), time.thread_time()
            kp = self._sense(frame, grippers)
            c2, cpu2 = time.perf_counter(), time.thread_time()
            positions = kp.positions_m[:, : self.target.target_m.shape[1]]
            lost = kp.status == SensorStatus.LOST or not np.all(np.isfinite(positions))
            if lost:
                events.append("sensor_lost")
                if history:
                    positions = history[-1]
            if not history:
                if not np.all(np.isfinite(positions)):
                    positions = np.zeros_like(self.target.target_m)
                for _ in range(self.history_len):
                    history.append(positions.copy())
            else:
                history.append(positions.copy())
            obs = self._observation(kp, np.stack(history), grippers, twist_prev.copy(), t)
            decision = self._decide(obs)
            c3, cpu3 = time.perf_counter(), time.thread_time()
            twist = np.asarray(decision.twist, dtype=float)
            bad_output = twist.shape != twist_prev.shape or not np.all(np.isfinite(twist))
            if bad_output:
                events.append("controller_bad_output")
                twist = np.zeros_like(twist_prev)
            ctx = TickContext(k, grippers.first_position_m, kp, positions, lost, str(decision.status), bad_output,
                              gripper_positions_m=grippers.positions_m)
            tripped = self._ask(Phase.PLAN, ctx, events, None)
            if lost or tripped is not None:
                twist = np.zeros_like(twist)
            servo = self._stream(twist)
            assert servo.last is not None
            m_status, motion_ms, rig_ms = servo.status, servo.motion_ms, servo.rig_ms
            ctx.refused_commands, ctx.motion_errors = servo.refused, servo.errors
            tripped = self._ask(Phase.ACT, ctx, events, tripped)
            if m_status not in ("ok", "limited"):
                events.append(f"motion_{m_status}")
            compute_ms = ((c2 - c1) + (c3 - c2)) * 1e3 + motion_ms
            rec = TickRecord(
                k=k, time_s=t, keypoints_m=positions.copy(), confidence=np.asarray(kp.confidence, float).copy(),
                sensor_status=kp.status.value, twist=twist.copy(), controller_status=decision.status,
                joint_positions_rad=_stacked(servo.last, "positions_rad"),
                joint_velocities_rad_s=_stacked(servo.last, "velocities_rad_s"),
                gripper_position_m=np.asarray(grippers.position_m, float).copy(),
                timings_ms={"render": (c1 - c0) * 1e3, "perceive": (c2 - c1) * 1e3, "control": (c3 - c2) * 1e3,
                            "motion": motion_ms, "physics": rig_ms, "perceive_cpu": (cpu2 - cpu1) * 1e3, "decision_cpu": (cpu3 - cpu1) * 1e3, **{f"ctrl_{k_}": v for k_, v in decision.info.items() if k_.endswith("_ms")}},
                compute_ms=compute_ms, missed_deadlines=0, events=events,
                controller_info={k_: v for k_, v in decision.info.items() if not k_.endswith("_ms")}, motion_status=m_status,
            )
            if truth is not None:
                d = self.target.target_m.shape[1]
                rec.truth_keypoints_m = truth.keypoints_m[:, :d].copy()
                rec.shape_error_m = shape_error_m(rec.truth_keypoints_m, self.target.target_m)
                rec.e_p_m2 = e_p_m2(rec.truth_keypoints_m, self.target.target_m)
            rec.timings_ms["gc"] = self._gc.between_ticks()  # outside the tick's timed work, before waiting for the next
            self.clock.plant_time((c0 - t_truth) + (c1 - c0) + rig_ms / 1e3)  # truth, render, physics: not the cell's
            missed = self.clock.wait_next(compute_ms / 1e3)
            rec.missed_deadlines = missed
            if missed:
                self._overruns += 1
                events.append("overrun")
            ctx.missed_deadlines = missed
            tripped = self._ask(Phase.PACE, ctx, events, tripped)
            ticks.append(rec)
            twist_prev = twist
            if tripped is not None:
                rule, verdict = tripped
                brake_s, at_rest, brake_refused = self.brake()
                stop = StopRecord(verdict.stop.value, rule.name, verdict.event, verdict.reason, k, t, brake_s, at_rest, brake_refused)
            if on_tick is not None:
                on_tick(rec, frame)
            if stop is not None:
                break
            if stop_when is not None and stop_when(ticks):
                break
        return LoopResult(ticks, stop is not None, stop.reason if stop is not None else "", self._overruns,
                          time.perf_counter() - self._wall0, self.rig.time_s() - self._t_start, stop,
                          floor_overrides=int(getattr(self.motion, "floor_overrides", 0)))  # optional: a MotionGenerator need not count

    def partial_result(self) -> LoopResult:
        """The ticks run so far (for a run ended by an exception or interrupt), as an unfaulted result."""
        ticks = list(getattr(self, "_ticks", []))
        wall = time.perf_counter() - getattr(self, "_wall0", time.perf_counter())
        return LoopResult(ticks, False, "", getattr(self, "_overruns", 0), wall,
                          self.rig.time_s() - getattr(self, "_t_start", self.rig.time_s()))


TcpPoses = Callable[[Sequence[JointState]], tuple[Pose, ...]]  # joint states -> every TCP pose (table frame), kinematics


class DualCoilingLoop(CoilingLoop):
    """The two-arm cell's loop: the same tick, safety and records as `CoilingLoop`, on a `MultiArmRig`.

    Per tick: every camera's frame (``rig.capture_views()``) → the `MultiViewKeypointSensor` (anchored by both TCP positions
    from the arms' kinematics) → the controller (a `DualObservation`; 12-D control: arm 0's twist then arm 1's, table
    frame) → the dual motion generator (``reset(states)``, ``step(u) -> one JointCommand per arm``) →
    ``rig.command_arms`` at servo rate. Rules: `coiler.safety.dual_rules` (table floor, gripper-to-gripper overstretch,
    slip at either gripper, and the shared ones). ``tcp_poses``: joint states → both TCP poses through the arms'
    kinematics (e.g. `controllers.dual_motion.DualTwistMotion.tcp_poses`). ``target``: a `DualControlTarget`.
    """

    def __init__(
        self,
        rig,
        sensor,
        controller: Controller,
        motion,
        tcp_poses: TcpPoses,
        target: DualControlTarget,
        history_len: int,
        servo_hz: float,
        config: LoopConfig,
        truth: GroundTruth | None = None,
        clock: TickClock | None = None,
        rules: list[SafetyRule] | None = None,
    ) -> None:
        self.tcp_poses = tcp_poses
        super().__init__(rig, sensor, controller, motion, None, target, history_len, servo_hz, config, truth, clock, rules)

    def _default_rules(self, realtime: bool) -> list[SafetyRule]:
        return dual_rules(self.config, self.target.target_m.shape[0], self.target.fiber_length_m, realtime)

    def _n_controls(self) -> int:
        return DUAL_N_U

    def _reset_cell(self) -> None:
        self.sensor.reset()
        self.controller.reset(self.target)
        self.motion.reset(self.rig.joint_states())

    def _grippers(self) -> GripperState:
        poses = tuple(self.tcp_poses(self.rig.joint_states()))
        q = poses[0].quaternion_xyzw  # arm 0's yaw about table z (of the tool x axis), for the record
        yaw = float(np.arctan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)))
        return GripperState(np.stack([np.asarray(p.position_m, float) for p in poses]), yaw, poses)

    def _capture(self):
        return tuple(self.rig.capture_views())

    def _sensor_step(self, frames, grippers: GripperState) -> Keypoints:
        return self.sensor.step(frames, grippers.position_m)

    def _observation(self, kp: Keypoints, history: np.ndarray, grippers: GripperState, twist_prev: np.ndarray, t: float):
        return DualObservation(kp, history, grippers.poses, twist_prev, t)

    def _stream(self, twist: np.ndarray) -> ServoTick:
        return stream_twist(self.rig, self.motion, twist, self.servo_steps, self.servo_dt_s, send=self.rig.command_arms)

    def _joint_speeds(self, last=None) -> np.ndarray:
        cmds = self.rig.joint_states() if last is None else last
        return np.concatenate([np.asarray(c.velocities_rad_s, float) for c in cmds])

    def _frame_time_s(self, frames) -> float:
        return frames[0].timestamp_s if frames else float("nan")

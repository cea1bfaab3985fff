"""The fixed-rate coiling loop: sense → predict/plan → act, one tick every 1/tick_hz seconds.

One loop serves every cell (the planar one-arm cell, the two-arm 3D cell): every camera's frame → the sensor, anchored by
every TCP → the controller (an `Observation` of k grippers; the cell's n_u-D control) → the motion generator → every
arm's command together. What a cell differs in reaches the loop as data from its set-up: the gripper poses' kinematics
(``grippers``), n_u, and the safety rules (`coiler.safety`).

The loop sees only the interfaces of `coiler.core.interfaces`: a `Rig` of 1..k arms (simulated or a real UR5 driver), a
`KeypointSensor` of 1..k views, a `Controller` (which owns its predictor) and a `MotionGenerator`; the gripper poses come
from the joint states through the arms' own kinematics. Ground truth, when the rig offers it, is read at the frame's instant and only logged (evaluation); nothing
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
from coiler.core.geometry import quat_yaw, yaw_quat
from coiler.core.interfaces import Controller, GroundTruth, KeypointSensor, MotionGenerator, Rig
from coiler.core.types import ControlDecision, ControlTarget, DualControlTarget, Frame, JointState, Keypoints, Observation, Pose, SensorStatus
from coiler.hot_path import TickGc
from coiler.metrics import e_p_m2, shape_error_m
from coiler.safety import Phase, SafetyConfig, SafetyRule, TickContext, default_rules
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


@dataclass(frozen=True)
class GripperState:
    """A tick's gripper poses from the joint states through the arms' kinematics (never the simulator's state).

    position_m: (3,) the TCP for one arm, (n_arms, 3) every TCP (arm 0 first) for several (the records keep this form);
    yaw_rad: arm 0's TCP yaw about table z; poses: every TCP pose (table frame), arm 0 first.
    """

    position_m: np.ndarray
    yaw_rad: float
    poses: tuple[Pose, ...] = ()

    @property
    def positions_m(self) -> np.ndarray | None:
        """(n_arms, 3) for several arms, None for one (the rules then read ``first_position_m``)."""
        p = np.asarray(self.position_m, float)
        return p if p.ndim == 2 else None

    @property
    def first_position_m(self) -> np.ndarray:
        """(3,) arm 0's TCP."""
        p = np.asarray(self.position_m, float)
        return p[0] if p.ndim == 2 else p

    @property
    def all_positions_m(self) -> np.ndarray:
        """(n_arms, 3) every TCP, arm 0 first (one arm: one row)."""
        return np.asarray(self.position_m, float).reshape(-1, 3)


#: joint states (one per arm) -> the tick's `GripperState` through the arms' kinematics (a cell's set-up provides it)
GripperKinematics = Callable[[Sequence[JointState]], GripperState]


def one_arm_grippers(gripper_pose: Callable[[np.ndarray], tuple[np.ndarray, float]]) -> GripperKinematics:
    """The `GripperKinematics` of one arm from ``gripper_pose(q) -> (TCP position (3,), yaw)`` (poses: position and a
    yaw-only orientation, for the observation)."""

    def grippers(states: Sequence[JointState]) -> GripperState:
        position, yaw = gripper_pose(states[0].positions_rad)
        return GripperState(position, yaw, (Pose(np.asarray(position, float), yaw_quat(yaw)),))

    return grippers


def pose_grippers(tcp_poses: Callable[[Sequence[JointState]], tuple[Pose, ...]]) -> GripperKinematics:
    """The `GripperKinematics` of k arms from ``tcp_poses(states) -> every TCP pose`` (arm 0's yaw from its quaternion)."""

    def grippers(states: Sequence[JointState]) -> GripperState:
        poses = tuple(tcp_poses(states))
        return GripperState(np.stack([np.asarray(p.position_m, float) for p in poses]), quat_yaw(poses[0].quaternion_xyzw), poses)

    return grippers


def _per_arm(cmds, attr: str) -> np.ndarray:
    """The commands' joint ``attr``: (6,) for one arm (the one-arm record), (n_arms, 6) for several."""
    a = np.stack([np.asarray(getattr(c, attr), float) for c in cmds])
    return a[0] if len(a) == 1 else a


def _speeds(cmds_or_states) -> np.ndarray:
    """Every joint's speed (rad/s) of every arm's command or joint state."""
    return np.concatenate([np.asarray(c.velocities_rad_s, float) for c in cmds_or_states])


class CoilingLoop:
    """One trial's loop. Build with the components, then `run`."""

    def __init__(
        self,
        rig: Rig,
        sensor: KeypointSensor,
        controller: Controller,
        motion: MotionGenerator,
        grippers: GripperKinematics,
        target: ControlTarget | DualControlTarget,
        history_len: int,
        servo_hz: float,
        config: LoopConfig,
        truth: GroundTruth | None = None,
        clock: TickClock | None = None,
        rules: list[SafetyRule] | None = None,
        *,
        n_u: int,
    ) -> None:
        """``grippers``: joint states → the tick's `GripperState` (the arms' kinematics, e.g. `one_arm_grippers`,
        `pose_grippers`); ``target``: what the controller is asked (its ``target_m`` (N, d) sets the keypoints' d);
        ``rules``: the cell's safety rules (None: `coiler.safety.default_rules` of a one-arm task); ``n_u``: the
        control's length (the cell's twist layout)."""
        self.rig, self.sensor, self.controller, self.motion = rig, sensor, controller, motion
        self.grippers = grippers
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
        self.rules = rules if rules is not None else default_rules(config, target, getattr(self.clock, "realtime", False))
        self.n_u = n_u
        self._gc = TickGc()

    # -------------------------------------------------------------------------------- the shared tick
    def _sense(self, frames, grippers: GripperState) -> Keypoints:
        """The sensor's keypoints; a sensor that raises (against its contract) counts as lost for this tick."""
        try:
            return self.sensor.step(frames, grippers.all_positions_m)
        except Exception:  # noqa: BLE001 - the loop must go on to a safe stop
            n, d = self.target.target_m.shape
            return Keypoints(np.full((n, d), np.nan), np.zeros(n), SensorStatus.LOST, frames[0].timestamp_s if frames else float("nan"))

    def _decide(self, obs: Observation) -> ControlDecision:
        """The controller's decision; a controller that raises (against its contract) gives no twist and a status."""
        try:
            return self.controller.step(obs)
        except Exception as err:  # noqa: BLE001 - the loop must go on to a safe stop
            return ControlDecision(np.full(self.n_u, np.nan), f"controller_error: {type(err).__name__}", {})

    def _stream(self, twist: np.ndarray) -> ServoTick:
        """One tick of servo streaming: the motion generator's commands (one per arm) to every arm together."""
        return stream_twist(self.rig, self.motion, twist, self.servo_steps, self.servo_dt_s, send=self.rig.command_arms)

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
        qd = _speeds(self.rig.joint_states())
        while float(np.max(np.abs(qd))) >= self.config.rest_speed_rad_s:
            if streamed >= self.config.brake_timeout_s - 1e-9:
                return streamed, False, refused
            tick = self._stream(zero)
            streamed += self.period_s
            refused += tick.refused
            self.clock.plant_time(tick.rig_ms / 1e3)
            self.clock.wait_next(tick.motion_ms / 1e3)
            qd = _speeds(tick.last) if tick.last is not None else np.zeros(6)
        return streamed, True, refused

    def _brake_quietly(self) -> None:
        """Best-effort brake while an exception is propagating (its own failure must not hide the first one)."""
        try:
            self.brake()
        except BaseException:  # noqa: BLE001
            pass

    def run(self, duration_s: float, stop_when: Callable[[list[TickRecord]], bool] | None = None,
            on_tick: Callable[[TickRecord, tuple[Frame, ...]], None] | None = None) -> LoopResult:
        """Run ticks until ``duration_s`` of rig time, a stop, or ``stop_when(ticks)`` is true.

        ``on_tick(record, frames)`` after each tick: ``frames`` are the camera frames the tick perceived (the ones its
        keypoints came from, one per view), so a caller draws on them without rendering again. An exception or interrupt
        (KeyboardInterrupt, a signal turned into an exception) brakes the arm and propagates.
        """
        if self.config.settle_s > 0:
            self.rig.advance(self.config.settle_s)
        self.sensor.reset()
        self.controller.reset(self.target)
        self.motion.reset(self.rig.joint_states())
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
            grippers = self.grippers(self.rig.joint_states())
            t_truth = time.perf_counter()
            truth = self.truth.truth() if self.truth is not None else None  # the frame's instant; evaluation only, untimed
            c0 = time.perf_counter()
            frames = tuple(self.rig.capture_views())
            c1, cpu1 = time.perf_counter(), time.thread_time()
            kp = self._sense(frames, grippers)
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
            obs = Observation(kp, np.stack(history), grippers.first_position_m, grippers.yaw_rad, twist_prev.copy(), t, grippers.poses)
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
                joint_positions_rad=_per_arm(servo.last, "positions_rad"),
                joint_velocities_rad_s=_per_arm(servo.last, "velocities_rad_s"),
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
                on_tick(rec, frames)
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

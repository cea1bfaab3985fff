"""The fixed-rate coiling loop: sense → predict/plan → act, one tick every 1/tick_hz seconds.

The loop sees only the interfaces of `coiler.core.interfaces`: a `Rig` (simulated or a real UR5 driver), a `KeypointSensor`, a
`Controller` (which owns its predictor) and a `MotionGenerator`; the gripper pose comes from the joint state through the arm's
own kinematics. Ground truth, when the rig offers it, is read at the frame's instant and only logged (evaluation); nothing
in the tick's decision depends on it.

Safety policy (each logged in the tick's ``events``):
- sensor ``lost``: zero twist (the motion generator decelerates within its jerk limits); ``lost_ticks_abort`` consecutive lost
  ticks end the trial as a fault. ``degraded``: the controller runs on the sensor's filled-in estimates.
- controller status other than ok: the controller has already returned a safe decelerating twist; the loop applies it.
- gripper-to-clip distance above ``overstretch_stop_fraction`` of the fiber length (from kinematics): protective stop, fault.
- a joint command refused by the rig (outside the limits): protective stop, fault.
- planar tasks: the TCP height (kinematics) leaving its start value by more than ``height_stop_m`` (the gripper would push
  the fiber into the table or lift it): protective stop, fault.
- the fiber slipping in the gripper: the marker next to the held one, when seen, is farther from the TCP (kinematics)
  than the arc length between them plus ``slip_margin_m`` (an inextensible fiber's chord never exceeds its arc) for
  ``slip_ticks`` consecutive ticks: protective stop, fault. (Measured over the 120 trials of the README's Table 2: at
  most 3.7 mm beyond the arc length; the default margin is 10 mm.)
- overrun (tick compute above the period): counted; with the wall clock the missed deadlines are skipped (see `coiler.clock`).
Latency model (lockstep): the command computed from the frame at t is applied from t on; real latency is one tick at most.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydantic import Field

from coiler.clock import LockstepClock, TickClock
from coiler.core.config import StrictModel
from coiler.core.interfaces import Controller, GroundTruth, KeypointSensor, MotionGenerator, Rig
from coiler.metrics import e_p_m2, shape_error_m
from coiler.servo import stream_twist
from coiler.core.types import ControlTarget, Frame, Observation, SensorStatus, n_controls


class LoopConfig(StrictModel):
    """Loop rates and safety thresholds."""

    tick_hz: float = Field(default=10.0, gt=0.0, le=1000.0, description="control rate (Hz); the paper's 10 Hz")
    lost_ticks_abort: int = Field(default=10, ge=1, description="consecutive 'lost' sensor ticks that end a trial as a fault")
    overstretch_stop_fraction: float = Field(default=0.98, gt=0.0, le=1.0, description="gripper-clip distance / fiber length that triggers a protective stop")
    height_stop_m: float = Field(default=0.005, gt=0.0, le=0.1, description="planar tasks: TCP height deviation from its start (kinematics) that triggers a protective stop")
    slip_margin_m: float = Field(default=0.01, gt=0.0, le=0.2, description="gripper slip: excess of the seen neighbour marker's distance to the TCP over the marker spacing (m)")
    slip_ticks: int = Field(default=3, ge=1, description="consecutive ticks over the slip margin that trigger a protective stop")
    settle_s: float = Field(default=0.5, ge=0.0, le=10.0, description="rig time after reset before the first tick (fiber comes to rest)")


@dataclass
class TickRecord:
    """Everything logged for one tick (SI units; timings in ms)."""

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


@dataclass
class LoopResult:
    ticks: list[TickRecord]
    faulted: bool
    fault_reason: str
    overruns: int
    wall_time_s: float
    sim_time_s: float


GripperPose = Callable[[np.ndarray], tuple[np.ndarray, float]]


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

    def _act(self, twist: np.ndarray) -> tuple[str, bool, float, float, np.ndarray, np.ndarray]:
        """Stream one tick of servo commands; returns (motion status, refused?, motion ms, rig ms, last q, last qd)."""
        tick = stream_twist(self.rig, self.motion, twist, self.servo_steps, self.servo_dt_s)
        assert tick.last is not None
        return tick.status, tick.refused > 0, tick.motion_ms, tick.rig_ms, tick.last.positions_rad, tick.last.velocities_rad_s

    def run(self, duration_s: float, stop_when: Callable[[list[TickRecord]], bool] | None = None,
            on_tick: Callable[[TickRecord, Frame], None] | None = None) -> LoopResult:
        """Run ticks until ``duration_s`` of rig time, a fault, or ``stop_when(ticks)`` is true.

        ``on_tick(record, frame)`` after each tick: ``frame`` is the camera frame the tick perceived (the one its
        keypoints came from), so a caller draws on it without rendering again.
        """
        if self.config.settle_s > 0:
            self.rig.advance(self.config.settle_s)
        self.sensor.reset()
        self.controller.reset(self.target)
        self.motion.reset(self.rig.joint_state())
        history: deque[np.ndarray] = deque(maxlen=self.history_len)
        ticks: list[TickRecord] = []
        lost_run = 0
        faulted, fault_reason = False, ""
        overruns = 0
        twist_prev: np.ndarray | None = None
        protective_stop = False
        slip_run = 0
        spacing_m = self.target.fiber_length_m / max(self.target.target_m.shape[0] - 1, 1)
        z_ref: float | None = None
        n_ticks = int(round(duration_s * self.config.tick_hz))
        wall0 = time.perf_counter()
        t_start = self.rig.time_s()
        self.clock.start()
        for k in range(n_ticks):
            events: list[str] = []
            t = round(k * self.period_s, 9)  # the fixed tick grid (drift-free; the rig clock agrees to float round-off)
            js = self.rig.joint_state()
            g_pos, g_yaw = self.gripper_pose(js.positions_rad)
            c0 = time.perf_counter()
            frame = self.rig.capture()
            c1 = time.perf_counter()
            truth = self.truth.truth() if self.truth is not None else None  # same instant as the frame; evaluation only
            kp = self.sensor.step(frame, g_pos[:2])
            c2 = time.perf_counter()
            positions = kp.positions_m[:, : self.target.target_m.shape[1]]
            if kp.status == SensorStatus.LOST or not np.all(np.isfinite(positions)):
                lost_run += 1
                events.append("sensor_lost")
                if history:
                    positions = history[-1]
            else:
                lost_run = 0
            if not history:
                if not np.all(np.isfinite(positions)):
                    positions = np.zeros_like(self.target.target_m)
                for _ in range(self.history_len):
                    history.append(positions.copy())
            else:
                history.append(positions.copy())
            if twist_prev is None:
                twist_prev = np.zeros(n_controls(self.target.target_m.shape[1]))  # planar: vx, vy, wz
            obs = Observation(kp, np.stack(history), g_pos, g_yaw, twist_prev.copy(), t)
            decision = self.controller.step(obs)
            c3 = time.perf_counter()
            twist = np.asarray(decision.twist, dtype=float)
            if twist.shape != twist_prev.shape or not np.all(np.isfinite(twist)):
                events.append("controller_bad_output")
                twist = np.zeros_like(twist_prev)
            if z_ref is None:
                z_ref = float(g_pos[2])
            if self.target.target_m.shape[1] == 2 and abs(float(g_pos[2]) - z_ref) > self.config.height_stop_m and not faulted:
                events.append("height_stop")
                faulted, fault_reason = True, f"TCP height left its start by {abs(float(g_pos[2]) - z_ref) * 1e3:.1f} mm"
                protective_stop = True
            reach = float(np.linalg.norm(g_pos[: self.target.clip_m.shape[0]] - self.target.clip_m))
            if reach > self.config.overstretch_stop_fraction * self.target.fiber_length_m:
                events.append("overstretch_stop")
                faulted, fault_reason = True, f"overstretch: gripper {reach:.3f} m from the clip (limit {self.config.overstretch_stop_fraction:.2f} L)"
                protective_stop = True
            if kp.status != SensorStatus.LOST and len(positions) >= 2 and float(kp.confidence[-2]) > 0.0:
                gap = float(np.linalg.norm(positions[-2, :2] - np.asarray(g_pos[:2], float))) - spacing_m
                slip_run = slip_run + 1 if gap > self.config.slip_margin_m else 0
                if slip_run:
                    events.append("gripper_slip")
                if slip_run >= self.config.slip_ticks and not faulted:
                    faulted, fault_reason = True, f"fiber slipped in the gripper: marker {len(positions) - 2} is {gap * 1e3:.0f} mm farther from the TCP than the marker spacing"
                    protective_stop = True
            if lost_run > 0:
                if lost_run >= self.config.lost_ticks_abort and not faulted:
                    faulted, fault_reason = True, f"sensor lost for {lost_run} consecutive ticks"
                    events.append("sensor_abort")
                twist = np.zeros_like(twist)
            if protective_stop:
                twist = np.zeros_like(twist)
            m_status, refused, motion_ms, rig_ms, q_cmd, qd_cmd = self._act(twist)
            if refused:
                events.append("command_refused")
                if not faulted:
                    faulted, fault_reason = True, "a joint command outside the limits was refused by the rig"
                protective_stop = True
            if m_status not in ("ok", "limited"):
                events.append(f"motion_{m_status}")
            compute_ms = ((c2 - c1) + (c3 - c2)) * 1e3 + motion_ms
            rec = TickRecord(
                k=k, time_s=t, keypoints_m=positions.copy(), confidence=np.asarray(kp.confidence, float).copy(),
                sensor_status=kp.status.value, twist=twist.copy(), controller_status=decision.status,
                joint_positions_rad=np.asarray(q_cmd, float).copy(), joint_velocities_rad_s=np.asarray(qd_cmd, float).copy(),
                gripper_position_m=np.asarray(g_pos, float).copy(),
                timings_ms={"render": (c1 - c0) * 1e3, "perceive": (c2 - c1) * 1e3, "control": (c3 - c2) * 1e3,
                            "motion": motion_ms, "physics": rig_ms, **{f"ctrl_{k_}": v for k_, v in decision.info.items() if k_.endswith("_ms")}},
                compute_ms=compute_ms, missed_deadlines=0, events=events,
                controller_info={k_: v for k_, v in decision.info.items() if not k_.endswith("_ms")}, motion_status=m_status,
            )
            if truth is not None:
                d = self.target.target_m.shape[1]
                rec.truth_keypoints_m = truth.keypoints_m[:, :d].copy()
                rec.shape_error_m = shape_error_m(rec.truth_keypoints_m, self.target.target_m)
                rec.e_p_m2 = e_p_m2(rec.truth_keypoints_m, self.target.target_m)
            missed = self.clock.wait_next(compute_ms / 1e3)
            rec.missed_deadlines = missed
            if missed:
                overruns += 1
                events.append("overrun")
            ticks.append(rec)
            twist_prev = twist
            if on_tick is not None:
                on_tick(rec, frame)
            if faulted and (lost_run >= self.config.lost_ticks_abort or protective_stop):
                break
            if stop_when is not None and stop_when(ticks):
                break
        return LoopResult(ticks, faulted, fault_reason, overruns, time.perf_counter() - wall0, self.rig.time_s() - t_start)

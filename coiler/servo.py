"""One 10 Hz tick of servo streaming: the motion generator's joint commands sent to the rig at the servo rate.

Shared by the loop, the path driver (task making), data collection and the perception bench, which differ only in
what a refused command or a motion fault means to them — that is the caller's decision, from the returned record.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coiler.core.interfaces import MotionGenerator, Rig
from coiler.core.types import JointCommand, MotionStatus

FAULT_STATUSES = (MotionStatus.ERROR.value, MotionStatus.STOPPED.value)


@dataclass(frozen=True)
class ServoTick:
    """What streaming one tick did: commands sent, how many the rig refused, the motion generator's last status,
    CPU time in the motion generator and in the rig (ms), the last command (one per arm in the two-arm cell; None if none was sent), and on how many
    servo cycles the motion generator reported an error (a mid-tick error would otherwise hide behind the last status)."""

    steps: int
    refused: int
    status: str
    motion_ms: float
    rig_ms: float
    last: JointCommand | tuple[JointCommand, ...] | None
    errors: int = 0

    @property
    def faulted(self) -> bool:
        return self.refused > 0 or self.status in FAULT_STATUSES


def stream_twist(rig: Rig, motion: MotionGenerator, twist: np.ndarray, steps: int, servo_dt_s: float,
                 stop_on_fault: bool = False, send: Callable[[object], bool] | None = None) -> ServoTick:
    """Send ``steps`` servo commands toward ``twist``, advancing the rig one servo period after each.

    stop_on_fault: stop at the first refused command or faulted motion status (the rig is not advanced past it);
    otherwise every step is streamed and refusals are counted (the loop reacts once per tick).
    send: how a command reaches the rig (the loop passes ``rig.command_arms``, with a motion generator giving one command
    per arm; default ``rig.command``, a one-arm rig's single command from a one-arm motion generator).
    """
    send = rig.command if send is None else send
    motion_s = rig_s = 0.0
    status, refused, done, errors = "ok", 0, 0, 0
    cmd = None
    for _ in range(steps):
        t0 = time.perf_counter()
        cmd = motion.step(twist)
        status = motion.status.value
        errors += status == "error"
        t1 = time.perf_counter()
        motion_s += t1 - t0
        if stop_on_fault and status in FAULT_STATUSES:
            break
        if not send(cmd):
            refused += 1
            if stop_on_fault:
                break
        rig.advance(servo_dt_s)
        rig_s += time.perf_counter() - t1
        done += 1
    return ServoTick(done, refused, status, motion_s * 1e3, rig_s * 1e3, cmd, errors)


class OneArmMotion:
    """A one-arm motion generator (``reset(state)``, ``step(twist) -> JointCommand``: `controllers.motion.TwistMotion`)
    in the form of `coiler.core.interfaces.MotionGenerator` for a cell of one arm: reset from every arm's joint state,
    one command per arm. Its other attributes (``status``, ``floor_overrides``, ``kinematics`` ...) are the inner one's."""

    def __init__(self, inner) -> None:
        self.inner = inner

    def reset(self, states) -> None:
        (state,) = states
        self.inner.reset(state)

    def step(self, twist: np.ndarray) -> tuple[JointCommand, ...]:
        return (self.inner.step(twist),)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

"""The path driver (task making) never drives a path half-way silently: a refused command or a faulted motion
generator raises, and streaming stops at that step."""

import numpy as np
import pytest

from coiler.core.types import JointCommand, JointState, MotionStatus
from coiler.path_driver import PathDriver


class Rig:
    def __init__(self, refuse_at=None):
        self.sent, self.advanced, self.refuse_at = 0, 0, refuse_at

    def joint_state(self): return JointState(np.zeros(6), np.zeros(6), 0.0)

    def command(self, cmd):
        self.sent += 1
        return self.refuse_at is None or self.sent < self.refuse_at

    def advance(self, dt_s): self.advanced += 1


class Motion:
    def __init__(self, fault_at=None): self.calls, self.fault_at, self.status = 0, fault_at, MotionStatus.OK

    def step(self, twist):
        self.calls += 1
        if self.fault_at is not None and self.calls >= self.fault_at:
            self.status = MotionStatus.ERROR
        return JointCommand(np.zeros(6), np.zeros(6))


def _driver(rig, motion):
    return PathDriver(rig, motion, tcp_pose=lambda q: np.eye(4), servo_hz=500.0, tick_hz=10.0)


def test_a_full_tick_streams_every_servo_step():
    rig = Rig()
    _driver(rig, Motion()).tick(np.zeros(3))
    assert rig.sent == rig.advanced == 50


def test_refused_command_raises_and_stops():
    rig = Rig(refuse_at=7)
    with pytest.raises(RuntimeError, match="refused"):
        _driver(rig, Motion()).tick(np.zeros(3))
    assert rig.sent == 7 and rig.advanced == 6


def test_motion_fault_raises_and_stops():
    rig = Rig()
    with pytest.raises(RuntimeError, match="motion generator reported 'error'"):
        _driver(rig, Motion(fault_at=5)).tick(np.zeros(3))
    assert rig.sent == 4 and rig.advanced == 4

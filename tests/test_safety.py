"""Each safety rule against hand-made tick contexts, then the loop's escalation policy against fakes (tests/test_loop.py)."""

import numpy as np
import pytest
from pydantic import ValidationError
from test_loop import FakeRig, FakeSensor, IntegratingMotion, N, PController, make_loop

from coiler.clock import WallClock
from coiler.core.types import ControlDecision, ControlTarget, JointCommand, Keypoints, MotionStatus, SensorStatus
from coiler.loop import LoopConfig
from coiler.safety import (
    CommandRefusedRule,
    GripperSlipRule,
    IntermittentSensorRule,
    ModelFaultRule,
    MotionErrorRule,
    OverrunRule,
    OverstretchRule,
    SafetyConfig,
    SafetyRule,
    SensorLostRule,
    StopKind,
    TcpHeightRule,
    TickContext,
    default_rules,
)
from coiler.servo import OneArmMotion


def ctx(k=0, g=(0.3, 0.0, 0.0005), lost=False, status="ok", bad=False, conf=None, positions=None, refused=0, motion_errors=0,
        missed=0):
    pos = positions if positions is not None else np.linspace(0, 1, N)[:, None] * np.array([[g[0], g[1]]])
    kp = Keypoints(pos, np.ones(N) if conf is None else conf, SensorStatus.LOST if lost else SensorStatus.OK, 0.0)
    c = TickContext(k, np.asarray(g, float), kp, pos, lost, status, bad)
    c.refused_commands, c.motion_errors, c.missed_deadlines = refused, motion_errors, missed
    return c


def test_rules_satisfy_the_protocol_and_config_is_validated():
    target = ControlTarget(np.zeros((N, 2)), np.ones(N), np.zeros(2), 0.6, -np.ones(2), np.ones(2))
    rules = default_rules(SafetyConfig(), target, realtime=True)
    assert all(isinstance(r, SafetyRule) for r in rules)
    assert any(isinstance(r, OverrunRule) for r in rules)
    assert not any(isinstance(r, OverrunRule) for r in default_rules(SafetyConfig(), target, realtime=False))
    with pytest.raises(ValidationError):
        SafetyConfig(lost_window_fraction=1.5)
    with pytest.raises(ValidationError):
        LoopConfig(model_fault_ticks=0)


def test_height_band_is_one_sided_below_at_the_table_top():
    rule = TcpHeightRule(band_m=0.005, table_clearance_m=0.0)
    assert rule.check(ctx(g=(0.3, 0, 0.0005))) is None  # the start height (the held fiber's axis) is the reference
    assert rule.check(ctx(g=(0.3, 0, 0.0049))) is None  # 4.4 mm up: inside the band
    up = rule.check(ctx(g=(0.3, 0, 0.0056)))
    assert up.stop is StopKind.PROTECTIVE and "up" in up.reason
    assert rule.check(ctx(g=(0.3, 0, 0.0001))) is None  # 0.4 mm down, still above the table top
    down = rule.check(ctx(g=(0.3, 0, -0.0001)))  # only 0.6 mm below the start, but under the table top
    assert down.stop is StopKind.PROTECTIVE and "below the table top" in down.reason
    rule.reset()
    assert rule.check(ctx(g=(0.3, 0, 0.02))) is None  # a new trial takes its own start height
    assert rule.check(ctx(g=(0.3, 0, 0.0149))).stop is StopKind.PROTECTIVE  # 5.1 mm down from a 20 mm start


def test_overstretch_rule():
    rule = OverstretchRule(np.zeros(2), 0.6, 0.97)
    assert rule.check(ctx(g=(0.58, 0.0, 0.0))) is None
    assert rule.check(ctx(g=(0.585, 0.0, 0.0))).event == "overstretch_stop"


def test_slip_rule_needs_consecutive_seen_ticks():
    rule = GripperSlipRule(spacing_m=0.05, margin_m=0.01, ticks=3)
    slipped = np.linspace(0, 1, N)[:, None] * np.array([[0.24, 0.0]])  # the fiber's end stays back: marker 11 at 0.22 m
    far = dict(g=(0.3, 0.0, 0.0), positions=slipped)
    assert rule.check(ctx(**far)).stop is None
    assert rule.check(ctx(**far)).stop is None
    hidden = np.ones(N)
    hidden[-2] = 0.0
    assert rule.check(ctx(conf=hidden, **far)) is None  # not seen: no evidence either way, the count is kept
    v = rule.check(ctx(**far))
    assert v.stop is StopKind.PROTECTIVE and "slipped" in v.reason
    rule.reset()
    assert rule.check(ctx()) is None  # a held fiber


def test_lost_and_intermittent_sensor_rules():
    lost = SensorLostRule(3)
    assert [lost.check(ctx(lost=x)) for x in (True, True, False, True, True)] == [None] * 5
    assert lost.check(ctx(lost=True)).stop is StopKind.FAULT
    # lost 9 ticks in every 10, never 10 in a row: the consecutive rule never fires, the window rule does
    window = IntermittentSensorRule(window_ticks=20, fraction=0.5)
    pattern = [k % 10 != 0 for k in range(40)]
    verdicts = [window.check(ctx(lost=x)) for x in pattern]
    first = next(i for i, v in enumerate(verdicts) if v is not None)
    assert first == 12 and verdicts[first].stop is StopKind.FAULT  # 11 of the last 13 > 50 % of 20
    calm = IntermittentSensorRule(window_ticks=20, fraction=0.5)
    rng = np.random.default_rng(0)
    assert all(calm.check(ctx(lost=bool(x))) is None for x in rng.random(2000) < 0.1)  # 10 % dropped frames ride through


def test_model_fault_rule_counts_nan_exception_and_invalid_twist():
    rule = ModelFaultRule(3)
    assert rule.check(ctx(status="model_nan")) is None
    assert rule.check(ctx(status="mpc_failed")) is None  # a solver failure is not a model fault: the count restarts
    assert rule.check(ctx(status="model_error: RuntimeError")) is None
    assert rule.check(ctx(bad=True)) is None
    v = rule.check(ctx(status="controller_error: ValueError"))
    assert v.stop is StopKind.FAULT and "3 consecutive" in v.reason


def test_act_and_pace_rules():
    assert CommandRefusedRule().check(ctx(refused=1)).stop is StopKind.PROTECTIVE
    assert CommandRefusedRule().check(ctx()) is None
    assert MotionErrorRule().check(ctx(motion_errors=2)).stop is StopKind.PROTECTIVE
    over = OverrunRule(3)
    assert [over.check(ctx(missed=m)) for m in (1, 1, 0, 1, 2)] == [None] * 5
    assert over.check(ctx(missed=1)).event == "overrun_stop"


# --- the loop's escalation, with the fakes of tests/test_loop.py ------------------------------------------------------

class NanController(PController):
    """Returns NaN (as a model whose output is not finite) from tick ``start`` for ``length`` ticks."""

    def __init__(self, start, length=10**9, status="model_nan"):
        self.start, self.length, self.status, self.calls = start, length, status, 0

    def step(self, obs):
        self.calls += 1
        if self.start <= self.calls - 1 < self.start + self.length:
            return ControlDecision(np.full(3, np.nan), self.status, {})
        return super().step(obs)


class RaisingController(PController):
    def step(self, obs):
        raise RuntimeError("bug")


def _loop(rig, controller=None, motion=None, sensor=None, clock=None, **cfg):
    loop = make_loop(rig, sensor=sensor, clock=clock, **cfg)
    if controller is not None:
        loop.controller = controller
    if motion is not None:
        loop.motion = OneArmMotion(motion)
    return loop


def test_model_nan_for_k_ticks_is_a_fault_stop_and_a_short_burst_rides_through():
    short = _loop(FakeRig(), NanController(start=5, length=4), model_fault_ticks=5).run(duration_s=3.0)
    assert not short.faulted and len(short.ticks) == 30
    assert all(np.all(r.twist == 0) for r in short.ticks[5:9])
    rig = FakeRig()
    res = _loop(rig, NanController(start=5), model_fault_ticks=5).run(duration_s=3.0)
    assert res.faulted and res.stop.kind == "fault" and res.stop.rule == "model_fault" and "model_nan" in res.fault_reason
    assert len(res.ticks) == 10 and "model_fault_stop" in res.ticks[-1].events
    assert res.stop.at_rest


def test_controller_that_raises_gets_zero_twist_then_a_fault_stop():
    res = _loop(FakeRig(), RaisingController(), model_fault_ticks=3).run(duration_s=3.0)
    assert res.faulted and "controller_error: RuntimeError" in res.fault_reason and len(res.ticks) == 3
    assert all("controller_bad_output" in r.events and np.all(r.twist == 0) for r in res.ticks)


class FlickeringSensor(FakeSensor):
    """Lost in 9 of every 10 ticks (never 10 in a row)."""

    def step(self, frames, gripper_positions_m=None):
        kp = super().step(frames, gripper_positions_m)
        if self.calls % 10 != 1:
            return Keypoints(np.full((N, 2), np.nan), np.zeros(N), SensorStatus.LOST, kp.timestamp_s)
        return kp


def test_intermittent_sensor_loss_is_a_fault_stop():
    rig = FakeRig()
    res = _loop(rig, sensor=FlickeringSensor(rig)).run(duration_s=10.0)
    assert res.faulted and res.stop.rule == "sensor_intermittent" and len(res.ticks) < 20


class ErrorMotion(IntegratingMotion):
    """Reports an error on one servo cycle in the middle of tick ``tick`` (the tick's last status is ok again)."""

    def __init__(self, dt, tick, steps_per_tick=50):
        super().__init__(dt)
        self.n, self.bad = 0, tick * steps_per_tick + 20

    def step(self, twist):
        self.n += 1
        self.status = MotionStatus.ERROR if self.n == self.bad + 1 else MotionStatus.OK
        return super().step(twist)


def test_motion_error_mid_tick_is_a_protective_stop():
    res = _loop(FakeRig(), motion=ErrorMotion(1 / 500, tick=3)).run(duration_s=3.0)
    assert res.faulted and res.stop.kind == "protective" and res.stop.rule == "motion_error" and len(res.ticks) == 4
    assert res.ticks[-1].motion_status == "ok"  # the last status hid it: the rule counts every servo cycle


def test_consecutive_overruns_with_the_wall_clock_are_a_protective_stop():
    now = [0.0]
    clock = WallClock(0.1, now=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))

    class SlowController(PController):
        def step(self, obs):
            now[0] += 0.25  # every tick computes 250 ms against a 100 ms period
            return super().step(obs)

    res = _loop(FakeRig(), SlowController(), clock=clock, overrun_stop_ticks=4).run(duration_s=10.0)
    assert res.faulted and res.stop.rule == "overrun" and len(res.ticks) == 4 and res.overruns == 4
    # headless (lockstep) the rule is not asked: a seed must fix a trial, whatever the machine's load
    res = _loop(FakeRig(), SlowController(), overrun_stop_ticks=4).run(duration_s=1.0)
    assert not res.faulted and len(res.ticks) == 10


class DiveMotion(IntegratingMotion):
    """Integrates the twist in x/y and sinks the 'TCP' (joint 2 here) by 1 mm per tick: a bad height hold."""

    def step(self, twist):
        cmd = super().step(twist)
        self.q[2] -= 0.001 / 50
        return JointCommand(self.q.copy(), cmd.velocities_rad_s)


def test_tcp_never_below_the_table_top_stop_fires_at_the_surface():
    rig = FakeRig()
    rig.q[2] = 0.0025  # start 2.5 mm above the table; the band (5 mm) would allow 2.5 mm below the table
    pose = lambda q: (np.r_[q[:3]], 0.0)  # noqa: E731
    loop = make_loop(rig, gripper_pose=pose)
    loop.motion = OneArmMotion(DiveMotion(1 / 500))
    res = loop.run(duration_s=5.0)
    assert res.faulted and res.stop.rule == "tcp_height" and "below the table top" in res.fault_reason
    z = [float(r.gripper_position_m[2]) for r in res.ticks]
    assert z[-1] < 0.0 <= z[-2]  # the first tick seen under the surface stops it (the motion floor keeps it above on a real arm)


def test_a_stop_brakes_to_rest_with_zero_twist():
    class LaggingMotion(IntegratingMotion):
        """First-order velocity lag (like a jerk-limited generator): a zero twist takes several ticks to come to rest."""

        def reset(self, state):
            super().reset(state)
            self.v = np.zeros(2)

        def step(self, twist):
            self.twists.append(np.asarray(twist, float).copy())
            self.v += (np.asarray(twist[:2]) - self.v) * 0.02
            self.q[:2] += self.v * self.dt
            qd = np.zeros(6)
            qd[:2] = self.v
            return JointCommand(self.q.copy(), qd)

    rig = FakeRig()
    motion = LaggingMotion(1 / 500)
    motion.twists = []
    res = _loop(rig, NanController(start=5), motion=motion, model_fault_ticks=2).run(duration_s=3.0)
    assert res.stop is not None and res.stop.at_rest and res.stop.brake_s > 0.1
    assert np.max(np.abs(rig.qd)) < LoopConfig().rest_speed_rad_s
    n_brake = int(round(res.stop.brake_s * 500))
    assert n_brake > 0 and all(np.all(t == 0) for t in motion.twists[-n_brake:])

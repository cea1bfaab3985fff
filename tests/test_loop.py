"""The loop and its clocks against fakes: drift-free deadlines, overrun policy, safety reactions, ordering of stages."""

import numpy as np
import pytest

from coiler.clock import LockstepClock, WallClock
from coiler.core.interfaces import Controller, GroundTruth, KeypointSensor, MotionGenerator, Rig
from coiler.core.types import ControlDecision, ControlTarget, Frame, JointCommand, JointState, Keypoints, MotionStatus, Pose, SensorStatus, Truth
from coiler.loop import CoilingLoop, LoopConfig, one_arm_grippers
from coiler.servo import OneArmMotion

N = 13


class FakeRig:
    """A 'rig' whose joint 0/1 are the gripper's x/y (m) and whose keypoints lie on the clip-gripper segment."""

    def __init__(self):
        self.q = np.array([0.5, 0.0, 0, 0, 0, 0], float)
        self.qd = np.zeros(6)
        self.t = 0.0
        self.refuse = False
        self.commands = 0

    def reset(self, seed): pass
    def capture(self): return Frame(np.zeros((4, 4, 3), np.uint8), None, self.t)
    def joint_state(self): return JointState(self.q.copy(), self.qd.copy(), self.t)

    def command(self, cmd):
        self.commands += 1
        if self.refuse:
            return False
        self.q, self.qd = cmd.positions_rad.copy(), cmd.velocities_rad_s.copy()
        return True

    def advance(self, dt_s): self.t += dt_s
    def time_s(self): return self.t

    arm_count = 1  # the `Rig` form: every arm's state and command (one arm), every camera's frame (one camera)
    def capture_views(self): return (self.capture(),)
    def joint_states(self): return (self.joint_state(),)
    def command_arms(self, cmds): return self.command(cmds[0])
    def tcp_poses(self): return (Pose(np.r_[self.q[:2], 0.0], np.array([0, 0, 0, 1.0])),)

    def keypoints(self):
        s = np.linspace(0, 1, N)[:, None]
        return s * self.q[None, :2]

    def truth(self):
        kp = np.hstack([self.keypoints(), np.zeros((N, 1))])
        return Truth(kp, Pose(np.r_[self.q[:2], 0.0], np.array([0, 0, 0, 1.0])), kp, self.t)


class FakeSensor:
    def __init__(self, rig, lost_from=None):
        self.rig, self.lost_from, self.calls = rig, lost_from, 0

    def reset(self): self.calls = 0

    def step(self, frames, gripper_positions_m=None):
        self.calls += 1
        if self.lost_from is not None and self.calls >= self.lost_from:
            return Keypoints(np.full((N, 2), np.nan), np.zeros(N), SensorStatus.LOST, frames[0].timestamp_s)
        return Keypoints(self.rig.keypoints(), np.ones(N), SensorStatus.OK, frames[0].timestamp_s)


class PController:
    """Drives the gripper (last keypoint) toward the target's last keypoint."""

    history_len = 3

    def reset(self, target): self.target = target

    def step(self, obs):
        err = self.target.target_m[-1] - obs.history_m[-1, -1]
        return ControlDecision(np.r_[np.clip(2.0 * err, -0.1, 0.1), 0.0], "ok", {"plan_ms": 0.01})


class IntegratingMotion:
    def __init__(self, dt): self.dt, self.status = dt, MotionStatus.OK
    def reset(self, state): self.q = state.positions_rad.copy()

    def step(self, twist):
        self.q[:2] += np.asarray(twist[:2]) * self.dt
        qd = np.zeros(6)
        qd[:2] = twist[:2]
        return JointCommand(self.q.copy(), qd)


def make_loop(rig, sensor=None, clock=None, gripper_pose=None, **cfg):
    target = ControlTarget(target_m=np.linspace(0, 1, N)[:, None] * np.array([[0.4, 0.2]]), weights=np.ones(N),
                           clip_m=np.zeros(2), fiber_length_m=0.6, workspace_min_m=np.array([-1, -1.0]),
                           workspace_max_m=np.array([1, 1.0]))
    pose = gripper_pose or (lambda q: (np.r_[q[:2], 0.0], 0.0))
    return CoilingLoop(rig, sensor or FakeSensor(rig), PController(), OneArmMotion(IntegratingMotion(1 / 500)), one_arm_grippers(pose),
                       target, history_len=3, servo_hz=500, config=LoopConfig(settle_s=0.0, **cfg), truth=rig, clock=clock, n_u=3)


def test_fakes_satisfy_the_protocols():
    rig = FakeRig()
    assert isinstance(rig, Rig) and isinstance(rig, GroundTruth)
    assert isinstance(FakeSensor(rig), KeypointSensor)
    assert isinstance(PController(), Controller)
    assert isinstance(OneArmMotion(IntegratingMotion(0.002)), MotionGenerator)


def test_loop_converges_and_keeps_fixed_rate_on_sim_time():
    rig = FakeRig()
    result = make_loop(rig).run(duration_s=5.0)
    assert len(result.ticks) == 50 and not result.faulted
    times = np.array([r.time_s for r in result.ticks])
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)
    assert rig.commands == 50 * 50  # 500 Hz servo, 10 Hz ticks
    assert result.ticks[-1].shape_error_m < 1e-3 < result.ticks[0].shape_error_m


def test_lost_sensor_stops_motion_then_aborts():
    rig = FakeRig()
    result = make_loop(rig, FakeSensor(rig, lost_from=5), lost_ticks_abort=3).run(duration_s=5.0)
    assert result.faulted and "sensor lost" in result.fault_reason
    lost = [r for r in result.ticks if "sensor_lost" in r.events]
    assert len(lost) == 3 and all(np.all(r.twist == 0) for r in lost)


def test_refused_command_is_a_protective_stop():
    rig = FakeRig()
    rig.refuse = True
    result = make_loop(rig).run(duration_s=2.0)
    assert result.faulted and "refused" in result.fault_reason and len(result.ticks) == 1


def test_overstretch_triggers_stop():
    rig = FakeRig()
    rig.q[:2] = [0.59, 0.0]  # 0.59 m from the clip on a 0.6 m fiber > 0.97 L
    result = make_loop(rig).run(duration_s=1.0)
    assert result.faulted and "overstretch" in result.fault_reason
    assert np.all(result.ticks[0].twist == 0)


def test_wall_clock_deadlines_are_drift_free_and_skip_missed_ticks():
    now = [0.0]
    sleeps = []

    def sleep(s):
        sleeps.append(s)
        now[0] += s

    clock = WallClock(0.1, now=lambda: now[0], sleep=sleep)
    clock.start()
    now[0] += 0.03  # tick 0 computes 30 ms
    assert clock.wait_next(0.03) == 0 and now[0] == pytest.approx(0.1)
    now[0] += 0.25  # tick 1 overruns by 150 ms: deadlines 0.2 and 0.3 are missed
    assert clock.wait_next(0.25) == 2
    assert now[0] == pytest.approx(0.4)  # re-aligned to the grid, not 0.35 + 0.1
    for _ in range(100):
        now[0] += 0.0123
        assert clock.wait_next(0.0123) == 0
    assert now[0] == pytest.approx(0.4 + 100 * 0.1)


def test_lockstep_clock_counts_overruns():
    clock = LockstepClock(0.1)
    assert clock.wait_next(0.02) == 0 and clock.wait_next(0.15) == 1


class SlippedSensor(FakeSensor):
    """The fiber's end has left the gripper: from tick 4 on the keypoints stay behind while the gripper moves on."""

    def step(self, frames, gripper_positions_m=None):
        kp = super().step(frames, gripper_positions_m)
        if self.calls >= 4:
            return Keypoints(kp.positions_m * 0.8, kp.confidence, kp.status, kp.timestamp_s)
        return kp


def test_fiber_slipping_in_the_gripper_is_a_protective_stop():
    rig = FakeRig()
    result = make_loop(rig, SlippedSensor(rig), slip_ticks=3).run(duration_s=3.0)
    assert result.faulted and "slipped" in result.fault_reason
    assert [("gripper_slip" in r.events) for r in result.ticks] == [False] * 3 + [True] * 3
    assert np.all(result.ticks[-1].twist == 0)
    assert not make_loop(FakeRig()).run(duration_s=3.0).faulted  # a held fiber never trips it


def test_tcp_height_drift_is_a_protective_stop():
    rig = FakeRig()
    result = make_loop(rig, gripper_pose=lambda q: (np.r_[q[:2], 0.01 * (rig.t > 0.45)], 0.0)).run(duration_s=2.0)
    assert result.faulted and "height" in result.fault_reason
    assert "height_stop" in result.ticks[-1].events and np.all(result.ticks[-1].twist == 0)


def test_wall_clock_on_a_simulated_plant_discounts_the_plant_time():
    """Rendering and physics of a simulator are the world's time: with ``simulated_plant`` a tick that spends 150 ms
    in the plant and 30 ms of its own work is on time; a real cell's clock (the default) counts the 150 ms."""
    def one_tick(simulated: bool) -> tuple[int, float]:
        now = [0.0]
        clock = WallClock(0.1, now=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s), simulated_plant=simulated)
        clock.start()
        now[0] += 0.18
        clock.plant_time(0.15)
        return clock.wait_next(0.03), now[0]

    missed, now = one_tick(True)
    assert missed == 0 and now == pytest.approx(0.25)  # the grid moved on by the plant's 150 ms: next deadline 0.25
    missed, now = one_tick(False)
    assert missed == 1 and now == pytest.approx(0.2)  # a real cell's clock: missed 0.1, re-aligned to 0.2


class GarbageSensor(FakeSensor):
    """Leaves reference cycles behind (as torch, CasADi and the tracker's helpers do) and notes whether the cyclic
    collector ran while it worked: enough cycles per frame to pass the automatic collector's threshold many times."""

    def __init__(self, rig):
        super().__init__(rig)
        self.inside, self.dropped = False, []

    def step(self, frames, gripper_positions_m=None):
        import weakref

        self.inside = True
        for _ in range(3000):
            a = {"ring": None}
            a["ring"] = [a]
        self.dropped.append(weakref.ref(type("Cycle", (), {})))  # a class is a cycle (its __mro__ and __dict__)
        self.inside = False
        return super().step(frames, gripper_positions_m)


def test_the_garbage_collector_stays_out_of_the_ticks_and_collects_between_them():
    import gc

    rig = FakeRig()
    sensor = GarbageSensor(rig)
    inside: list[int] = []

    def watch(phase, info):
        if phase == "start" and sensor.inside:
            inside.append(info["generation"])

    enabled = gc.isenabled()
    gc.callbacks.append(watch)
    try:
        result = make_loop(rig, sensor).run(duration_s=1.0)
    finally:
        gc.callbacks.remove(watch)
    assert len(result.ticks) == 10
    assert inside == []  # 30 000 cycles made inside the sensor and not one collection there
    assert all(ref() is None for ref in sensor.dropped)  # yet every tick's garbage was collected (between the ticks)
    assert all(r.timings_ms["gc"] >= 0.0 for r in result.ticks)
    assert gc.isenabled() == enabled and gc.get_freeze_count() == 0  # the process's collector as it was

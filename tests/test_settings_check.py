"""Settings that must agree across files: rates (loop tick, MPC step, servo, path driver) and the stretch bounds (the MPC's
constraint vs the loop's protective stop) — one-line errors at load, and sideways motion at the MPC's limit runs on."""

import numpy as np
import pytest

from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.core.types import ControlTarget, Frame, JointCommand, JointState, Keypoints, MotionStatus, SensorStatus
from coiler.loop import CoilingLoop, LoopConfig, one_arm_grippers
from coiler.path_driver import PathDriver
from coiler.settings_check import check_rates, check_stretch, sideways_reach_m
from controllers.config import MPCConfig
from controllers.jacobian_sources import ConstantJacobianSource
from controllers.shape_controller import MpcShapeController
from sim_rig.rig import load_robot_config

ROOT = config_root()
LOOP = load(LoopConfig, ROOT / "loop.yaml")
MPC = load(MPCConfig, ROOT / "controllers" / "mpc.yaml")
N, L = 13, 0.6


def test_shipped_settings_agree():
    check_rates(LOOP, MPC, load_robot_config(None).servo_hz, ROOT)
    for length in (0.6, 1.0):
        check_stretch(LOOP, MPC, length, 2, ROOT)


@pytest.mark.parametrize("loop, mpc, servo_hz, fragment", [
    (LOOP, MPC.model_copy(update={"dt_s": 0.05}), 500.0, "mpc.yaml: field 'dt_s': expected the loop's tick period 1/tick_hz = 0.1 s"),
    (LOOP.model_copy(update={"tick_hz": 20.0}), MPC, 500.0, "mpc.yaml: field 'dt_s': expected the loop's tick period 1/tick_hz = 0.05 s"),
    (LOOP.model_copy(update={"tick_hz": 30.0}), MPC.model_copy(update={"dt_s": 1 / 30}), 500.0, "loop.yaml: field 'tick_hz': expected a whole divisor of the servo rate 500 Hz"),
])
def test_rates_that_disagree_are_one_line(loop, mpc, servo_hz, fragment):
    with pytest.raises(ConfigError) as info:
        check_rates(loop, mpc, servo_hz, ROOT)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_path_driver_rate_must_divide_the_servo_rate():
    with pytest.raises(ConfigError, match="tick rate 30 Hz does not divide the servo rate 500 Hz"):
        PathDriver(None, None, None, servo_hz=500.0, tick_hz=30.0)


def test_stretch_bound_without_margin_below_the_stop_is_rejected():
    assert sideways_reach_m(MPC, L, 2) == pytest.approx(np.hypot(0.97 * L, np.hypot(0.08, 0.08) * 0.1))
    with pytest.raises(ConfigError) as info:
        check_stretch(LOOP.model_copy(update={"overstretch_stop_fraction": 0.97}), MPC, L, 2, ROOT)
    msg = str(info.value)
    assert "mpc.yaml: field 'overstretch_fraction'" in msg and "overstretch_stop_fraction 0.97" in msg and "\n" not in msg


class _PlanarArm:
    """Rig + sensor + motion in one: the gripper is a point (joints 0, 1 = x, y) that follows the twist exactly; the
    keypoints lie on the straight clip→gripper chord (a taut fiber: the worst case for stretch)."""

    def __init__(self, xy):
        self.q, self.t = np.r_[xy, np.zeros(4)], 0.0
        self.status = MotionStatus.OK

    # Rig
    def reset(self, seed=0): pass
    def capture(self): return Frame(np.zeros((2, 2, 3), np.uint8), None, self.t)
    def joint_state(self): return JointState(self.q.copy(), np.zeros(6), self.t)
    def command(self, cmd):
        self.q = cmd.positions_rad.copy()
        return True
    def advance(self, dt_s): self.t += dt_s
    def time_s(self): return self.t
    arm_count = 1
    def capture_views(self): return (self.capture(),)
    def joint_states(self): return (self.joint_state(),)
    def command_arms(self, cmds): return self.command(cmds[0])

    # KeypointSensor (a tuple of frames) and MotionGenerator (a twist)
    def step(self, frames_or_twist, gripper_positions_m=None):
        if isinstance(frames_or_twist, tuple):
            kp = np.linspace(0.0, 1.0, N)[:, None] * self.q[None, :2]
            return Keypoints(kp, np.ones(N), SensorStatus.OK, frames_or_twist[0].timestamp_s)
        frame_or_twist = frames_or_twist
        q = self.q.copy()  # MotionGenerator: integrate the twist over one servo period (1/500 s)
        q[:2] += np.asarray(frame_or_twist[:2]) / 500.0
        self.q_cmd = q
        return JointCommand(q, np.zeros(6))


def _sideways_at_the_limit(loop_cfg: LoopConfig):
    """The gripper starts on the MPC's stretch limit (0.97 L from the clip, on +x); the target's gripper end lies along
    the tangent there, out of reach, so the plan presses against the bound and slides along the limit circle. Returns the
    loop's result and the farthest reach (fraction of L)."""
    r = MPC.overstretch_fraction * L
    arm = _PlanarArm([r, 0.0])
    s = np.linspace(0.0, 1.0, N)[:, None]
    target = ControlTarget(s * np.array([[r, 0.3]]), np.ones(N), np.zeros(2), L, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    J = np.kron(s, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))  # keypoint i moves with s_i times the gripper
    ctrl = MpcShapeController(ConstantJacobianSource(J), MPC.model_copy(update={"osqp": MPC.osqp.model_copy(update={"time_limit_s": 0.0})}), N, 2, 3)

    class Motion:
        status = MotionStatus.OK
        def reset(self, states): pass
        def step(self, twist): return (arm.step(np.asarray(twist)),)

    reach = []
    loop = CoilingLoop(arm, arm, ctrl, Motion(), one_arm_grippers(lambda q: (np.r_[q[:2], 0.0], 0.0)), target,
                       history_len=ctrl.history_len, servo_hz=500.0, config=loop_cfg.model_copy(update={"settle_s": 0.0}), n_u=3)
    result = loop.run(3.0, on_tick=lambda rec, frame: reach.append(np.linalg.norm(rec.gripper_position_m[:2]) / L))
    return result, max(reach)


def test_sideways_motion_at_the_mpc_limit_does_not_trip_the_loop_stop():
    result, reach = _sideways_at_the_limit(LOOP)
    assert not result.faulted and not any("overstretch_stop" in r.events for r in result.ticks), result.fault_reason
    moved = np.degrees(np.arctan2(result.ticks[-1].gripper_position_m[1], result.ticks[-1].gripper_position_m[0]))
    assert moved > 20.0  # it did slide along the limit
    assert MPC.overstretch_fraction < reach < LOOP.overstretch_stop_fraction  # beyond the MPC's bound, inside the stop
    # The stop the loop had before (at the MPC's own bound, 0.97 L) tripped on exactly this motion.
    old, _ = _sideways_at_the_limit(LOOP.model_copy(update={"overstretch_stop_fraction": MPC.overstretch_fraction}))
    assert old.faulted and "overstretch" in old.fault_reason

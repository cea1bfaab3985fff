"""TwistMotion: limits hold over thousands of seeded random twist sequences; planar twists are tracked on a line."""

import math

import numpy as np
import pytest
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, RuckigError, Synchronization

from coiler.core.config import config_root, load
from coiler.core.errors import CoilerError
from coiler.core.interfaces import MotionGenerator
from coiler.core.schemas import RobotConfig
from coiler.core.types import JointState
from coiler.core.ur5 import UR5Kinematics
from controllers.config import MotionConfig
from controllers.motion import MotionStatus, TwistMotion, braking_speed, ruckig_cycle, stopping_distance

TOL = 1e-7


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load(RobotConfig, config_root() / "robot.yaml")


def _state(q) -> JointState:
    return JointState(positions_rad=np.asarray(q, float), velocities_rad_s=np.zeros(6), timestamp_s=0.0)


def _check_limits(motion: TwistMotion, commands: list, q0: np.ndarray, label: str, v0: np.ndarray | None = None) -> None:
    """Velocity, acceleration (first difference) and jerk (second difference) of the command stream within limits."""
    dt = motion.dt_s
    lim = motion.robot.limits
    v = np.array([np.zeros(6) if v0 is None else v0] + [c.velocities_rad_s for c in commands])
    p = np.array([q0] + [c.positions_rad for c in commands])
    acc = np.diff(v, axis=0) / dt
    jerk = np.diff(v, n=2, axis=0) / dt**2
    assert np.all(np.abs(v) <= motion.v_max * (1 + TOL) + TOL), f"{label}: velocity {np.abs(v).max(axis=0)} > {motion.v_max}"
    assert np.all(np.abs(acc) <= motion.a_max * (1 + 1e-6) + 1e-6), f"{label}: acceleration {np.abs(acc).max(axis=0)} > {motion.a_max}"
    assert np.all(np.abs(jerk) <= motion.j_max * (1 + 1e-5) + 1e-4), f"{label}: jerk {np.abs(jerk).max(axis=0)} > {motion.j_max}"
    assert np.all(p >= np.array(lim.position_min_rad) - TOL) and np.all(p <= np.array(lim.position_max_rad) + TOL), f"{label}: position limit"
    # Positions integrate the velocities (trapezoid rule is exact up to the jerk term, O(J dt^3)).
    np.testing.assert_allclose(np.diff(p, axis=0), dt * (v[1:] + v[:-1]) / 2, atol=np.max(motion.j_max) * dt**3)


def test_satisfies_the_protocol(robot):
    assert isinstance(TwistMotion(robot), MotionGenerator)


def _ruckig_stop_distance(v: float, a: float, A: float, J: float) -> float:
    """Independent truth: the distance Ruckig's own time-optimal velocity-interface stop covers."""
    otg, inp, out = Ruckig(1, 1e-4), InputParameter(1), OutputParameter(1)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v], [a]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10.0], [A], [J]
    inp.synchronization = Synchronization.No
    while otg.update(inp, out) == Result.Working:
        out.pass_to_input(inp)
    return out.new_position[0]


def test_braking_helpers_match_ruckig_and_invert():
    A, J = 4.0, 40.0
    for v in (0.01, 0.3, 1.0, 3.0):
        s = stopping_distance(v, 0.0, A, J)
        assert braking_speed(s, A, J) == pytest.approx(v, rel=1e-9)
        assert _ruckig_stop_distance(v, 0.0, A, J) == pytest.approx(s, rel=1e-3)
        # With an acceleration still pushing the joint on, the exact time-optimal stop is longer but still covered.
        s_acc = stopping_distance(v, 2.0, A, J)
        assert _ruckig_stop_distance(v, 2.0, A, J) == pytest.approx(s_acc, rel=1e-3)
        # A deceleration already under way shortens the real stop; the estimate stays an upper bound.
        assert _ruckig_stop_distance(v, -2.0, A, J) <= stopping_distance(v, -2.0, A, J) + 1e-9


def test_random_twist_sequences_stay_within_all_limits(robot):
    """2000 seeded sequences of piecewise-constant random twists (planar and 6D, some far beyond the limits, some NaN)."""
    motion = TwistMotion(robot)
    rng = np.random.default_rng(12345)
    q_home = np.array(robot.home_rad)
    statuses = set()
    for seq in range(2000):
        q0 = q_home + rng.uniform(-0.5, 0.5, 6)
        motion.reset(_state(q0))
        commands = []
        while len(commands) < 25:
            scale = rng.choice([0.05, 0.3, 3.0])  # gentle, brisk, far beyond the joint velocity limits
            twist = rng.normal(0.0, scale, 6 if rng.random() < 0.3 else 3)
            if rng.random() < 0.03:
                twist[rng.integers(twist.size)] = np.nan
            for _ in range(int(rng.integers(1, 15))):
                commands.append(motion.step(twist))
                statuses.add(motion.status)
        _check_limits(motion, commands, q0, f"sequence {seq}")
    assert {MotionStatus.OK, MotionStatus.LIMITED, MotionStatus.ERROR} <= statuses


def test_position_limits_are_respected_while_pushing_into_them(robot):
    """Tight joint ranges around home: twists that drive joints into them slow down and stop before the limits."""
    home = np.array(robot.home_rad)
    limits = robot.limits.model_copy(update={"position_min_rad": tuple(home - 0.15), "position_max_rad": tuple(home + 0.15)})
    tight = robot.model_copy(update={"limits": limits})
    motion = TwistMotion(tight, MotionConfig(velocity_scale=1.0))
    rng = np.random.default_rng(7)
    lo, hi = np.array(limits.position_min_rad), np.array(limits.position_max_rad)
    hit_limit = 0
    for seq in range(120):
        motion.reset(_state(home + rng.uniform(-0.1, 0.1, 6)))
        q0 = motion.commanded_positions()
        twist = rng.normal(0.0, 0.5, 6)
        commands = [motion.step(twist) for _ in range(250)]
        _check_limits(motion, commands, q0, f"tight sequence {seq}")
        p = np.array([c.positions_rad for c in commands])
        assert np.all(p >= lo + motion.config.position_margin_rad - TOL) and np.all(p <= hi - motion.config.position_margin_rad + TOL)
        hit_limit += motion.status is MotionStatus.LIMITED
    assert hit_limit > 60  # the pushes did reach the limits


def test_constant_planar_twist_moves_the_tcp_on_a_line_tool_down(robot):
    motion = TwistMotion(robot)
    q0 = np.array(robot.home_rad)
    motion.reset(_state(q0))
    kin = motion.kinematics
    twist = np.array([0.06, -0.04, 0.4])
    poses = [kin.tcp_pose(motion.step(twist).positions_rad) for _ in range(1000)]
    ramp = int(0.5 / motion.dt_s)  # well past Ruckig's ramp-up
    P = np.array([T[:3, 3] for T in poses])
    t = np.arange(len(P)) * motion.dt_s
    line = P[ramp, :2] + np.outer(t[ramp:] - t[ramp], twist[:2])
    assert np.abs(P[ramp:, :2] - line).max() < 2e-4  # m
    assert np.abs(P[:, 2] - kin.tcp_pose(q0)[2, 3]).max() < 1e-4  # height held
    axes = np.array([T[:3, 2] for T in poses])
    assert np.arccos(np.clip(-axes[:, 2], -1, 1)).max() < 1e-3  # tool pointing down (rad)
    yaw = [math.atan2(T[1, 0], T[0, 0]) for T in poses]
    rate = np.diff(np.unwrap(yaw))[ramp:] / motion.dt_s
    np.testing.assert_allclose(rate, twist[2], atol=1e-3)
    assert motion.status is MotionStatus.OK


def test_six_vector_twist_is_tracked(robot):
    motion = TwistMotion(robot)
    motion.reset(_state(robot.home_rad))
    twist = np.array([0.02, 0.03, -0.04, 0.1, -0.05, 0.2])
    q = [motion.step(twist).positions_rad for _ in range(600)]
    J = motion.kinematics.jacobian(q[-1])
    qd = (q[-1] - q[-2]) / motion.dt_s
    np.testing.assert_allclose(J @ qd, twist, atol=2e-3)


def test_nan_twist_decelerates_with_error_status_then_recovers(robot):
    motion = TwistMotion(robot)
    motion.reset(_state(robot.home_rad))
    for _ in range(300):
        motion.step(np.array([0.05, 0.0, 0.0]))
    speed = np.abs(motion.commanded_velocities()).max()
    assert speed > 0.01
    bad = [np.array([np.nan, 0.0, 0.0]), np.array([1.0, 2.0]), "fast", None]
    for i in range(400):
        cmd = motion.step(bad[i % len(bad)])
        assert motion.status is MotionStatus.ERROR
    assert np.abs(cmd.velocities_rad_s).max() < 1e-9
    motion.step(np.array([0.05, 0.0, 0.0]))
    assert motion.status is MotionStatus.OK


def test_stop_latches_a_protective_stop_until_resume(robot):
    motion = TwistMotion(robot)
    motion.reset(_state(robot.home_rad))
    for _ in range(300):
        motion.step(np.array([0.0, 0.06, 0.0]))
    motion.stop()
    q_before, v_before = motion.commanded_positions(), motion.commanded_velocities()
    commands = [motion.step(np.array([0.0, 0.06, 0.0])) for _ in range(400)]
    assert motion.status is MotionStatus.STOPPED and motion.stopped
    assert np.abs(commands[-1].velocities_rad_s).max() < 1e-9
    _check_limits(motion, commands, q_before, "stop", v_before)
    motion.resume()
    for _ in range(300):
        motion.step(np.array([0.0, 0.06, 0.0]))
    assert np.abs(motion.commanded_velocities()).max() > 0.01


def test_near_a_singularity_the_motion_is_damped_and_reported(robot):
    motion = TwistMotion(robot)
    q = np.array(robot.home_rad)
    q[4] = 1e-3  # wrist singularity: joint 5 near zero aligns joints 4 and 6
    motion.reset(_state(q))
    commands = [motion.step(np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0])) for _ in range(200)]
    assert motion.status is MotionStatus.SINGULAR or motion.manipulability < motion.config.manipulability_threshold
    assert all(np.all(np.isfinite(c.velocities_rad_s)) for c in commands)
    _check_limits(motion, commands, q, "singular")


def test_reset_rejects_bad_states(robot):
    motion = TwistMotion(robot)
    with pytest.raises(CoilerError, match="joint 2"):
        motion.reset(_state([0.0, -1.0, 4.0, 0.0, 0.0, 0.0]))
    with pytest.raises(CoilerError, match="finite"):
        motion.reset(_state([np.nan, 0, 0, 0, 0, 0]))


def test_shipped_motion_config_loads_and_bad_files_are_one_line_errors(tmp_path):
    from coiler.core.config import load_named
    from coiler.core.errors import ConfigError

    assert load_named(MotionConfig, "controllers", "motion").velocity_scale <= 1.0
    for body, fragment in (("velocity_scale: 1.5\n", "field 'velocity_scale'"), ("synchronization: fast\n", "field 'synchronization'"),
                           ("servo_hz: 500\n", "unknown key 'servo_hz'")):  # fmt: skip
        path = tmp_path / "motion.yaml"
        path.write_text(body)
        with pytest.raises(ConfigError) as info:
            load(MotionConfig, path)
        assert str(path) in str(info.value) and fragment in str(info.value)


def test_step_before_reset_is_a_setup_error(robot):
    with pytest.raises(CoilerError, match="before reset"):
        TwistMotion(robot).step(np.zeros(3))


def test_no_twist_drives_the_tcp_through_the_floor(robot):
    """A twist straight down (a bad target) slows to the floor zone and never crosses the floor, on any servo command."""
    from coiler.core.ur5 import UR5Kinematics

    kin = UR5Kinematics(robot)
    q0 = np.array(robot.home_rad)
    z0 = float(kin.tcp_pose(q0)[2, 3])
    cfg = MotionConfig(tcp_floor_m=z0 - 0.01, floor_zone_m=2e-4)  # the 'table' 10 mm under the start
    motion = TwistMotion(robot, cfg)
    motion.reset(_state(q0))
    z = [float(kin.tcp_pose(motion.step(np.array([0.02, 0.0, -0.05, 0.0, 0.0, 0.0])).positions_rad)[2, 3])
         for _ in range(int(2.0 * robot.servo_hz))]
    assert min(z) >= cfg.tcp_floor_m  # every command
    assert z[-1] == pytest.approx(cfg.tcp_floor_m + cfg.floor_zone_m, abs=1e-4)  # it rests at the zone's top
    assert z[100] < z0 - 0.004  # and it did go down at the commanded speed while far from the floor


def test_twist_steps_keep_the_tcp_in_its_plane(robot):
    """Planar twists restarting from zero and reversing (case4-like: 0.08 m/s, 0.6 rad/s about the TCP) keep every
    commanded TCP pose (forward kinematics of the commanded joints) in the start plane, tool down: the twist is shaped
    in Cartesian space, not joint by joint."""
    motion = TwistMotion(robot, load_named_motion())
    q0 = np.array(robot.home_rad)
    motion.reset(_state(q0))
    kin = motion.kinematics
    z0 = float(kin.tcp_pose(q0)[2, 3])
    twists = [(0.08, 0.0, 0.6), (0.0, 0.0, 0.0), (-0.05, 0.06, -0.6), (0.0, 0.0, 0.0), (0.06, 0.06, 0.0), (-0.06, -0.06, 0.6)]
    commands = []
    for tw in twists:
        commands += [motion.step(np.array(tw)) for _ in range(int(0.1 * robot.servo_hz))]  # one 10 Hz tick each
    poses = [kin.tcp_pose(c.positions_rad) for c in commands]
    dz = np.array([T[2, 3] for T in poses]) - z0
    assert np.abs(dz).max() < 5e-5  # m (joint-by-joint shaping left the plane by ~1 mm here)
    assert np.arccos(np.clip([-T[2, 2] for T in poses], -1, 1)).max() < 1e-3  # tool down (rad)
    _check_limits(motion, commands, q0, "twist steps")


def test_six_vector_twist_step_moves_the_tcp_on_its_line(robot):
    """A 6D twist step from rest along x: the TCP leaves the x line by under 0.05 mm while the twist ramps up."""
    motion = TwistMotion(robot, load_named_motion())
    q0 = np.array(robot.home_rad)
    motion.reset(_state(q0))
    kin = motion.kinematics
    p0 = kin.tcp_pose(q0)[:3, 3]
    P = np.array([kin.tcp_pose(motion.step(np.array([0.08, 0.0, 0.0, 0.0, 0.0, 0.0])).positions_rad)[:3, 3] for _ in range(200)])
    assert P[-1, 0] - p0[0] > 0.01  # it moved along x
    assert np.abs(P[:, 1:] - p0[1:]).max() < 5e-5


def load_named_motion() -> MotionConfig:
    from coiler.core.config import load_named

    return load_named(MotionConfig, "controllers", "motion")


def _hard_phase_sync_input() -> InputParameter:
    """A Cartesian shaping cycle recorded in a two-arm trial (table1_b, ¼ Cartesian jerk) on which Ruckig 0.x's phase
    synchronisation raised instead of returning, ending the batch."""
    inp = InputParameter(6)
    inp.control_interface = ControlInterface.Velocity
    inp.synchronization = Synchronization.Phase
    inp.current_velocity = [0.05510120157880825, -0.004042486817547155, 0.07116659740575179, 0.007463877752493898,
                            -0.009321347476235494, -0.003903844629102961]
    inp.current_acceleration = [0.2587043470843647, 0.1326868075563941, 0.257391762604913, -0.01935595153526602,
                                -0.01015516799646461, 0.01903923031005275]
    inp.target_velocity = [0.06402492680552124, 0.002763849040008022, 0.07999988514146593, 0.006141041166721056,
                           -0.009412562235774575, -0.002602452599769328]
    inp.max_velocity = [1000.0] * 6
    inp.max_acceleration = [1.0, 1.0, 1.0, 4.0, 4.0, 4.0]
    inp.max_jerk = [3.75, 3.75, 3.75, 15.0, 15.0, 15.0]
    return inp


def test_a_ruckig_cycle_that_raises_is_retried_unsynchronised_within_the_limits():
    inp, out = _hard_phase_sync_input(), OutputParameter(6)
    assert ruckig_cycle(Ruckig(6, 0.002), inp, out) in (Result.Working, Result.Finished)
    assert inp.synchronization == Synchronization.Phase  # the caller's setting is kept for the next cycle
    a = np.array(out.new_acceleration)
    assert np.all(np.abs(a) <= np.array(inp.max_acceleration) + 1e-9)
    dv = np.array(out.new_velocity) - np.array(inp.current_velocity)
    assert np.all(dv * (np.array(inp.target_velocity) - np.array(inp.current_velocity)) >= -1e-12)  # towards the target


class _Raising:
    """A Ruckig stand-in whose every cycle raises (a fault the binding can produce)."""

    def update(self, inp, out):
        raise RuckigError("calculation failed")


def test_a_ruckig_cycle_that_keeps_raising_is_an_error_result_not_an_exception():
    inp = _hard_phase_sync_input()
    assert ruckig_cycle(_Raising(), inp, OutputParameter(6)) is Result.Error
    inp.synchronization = Synchronization.No
    assert ruckig_cycle(_Raising(), inp, OutputParameter(6)) is Result.Error


def _on_table(robot: RobotConfig, z_m: float) -> np.ndarray:
    """Joint angles putting the TCP at (0.25, 0.45, z_m) in the table frame, tool pointing down (DLS IK from home)."""
    from sim_rig.ur5 import dls_ik  # imports pybullet (its banner): only for the tests that start on the table

    kin = UR5Kinematics(robot)
    q0 = np.array(robot.home_rad)
    R = kin.tcp_pose(q0)[:3, :3]
    q = dls_ik(kin, q0, np.array([0.25, 0.45, z_m]), R, np.array(robot.limits.position_min_rad),
               np.array(robot.limits.position_max_rad), tolerance_m=1e-9)
    assert abs(kin.tcp_pose(q)[2, 3] - z_m) < 1e-8
    return q


def _random_faulty_twists(rng: np.random.Generator, cycles: int):
    """Yields (action, twist) for `cycles` servo cycles: runs of downward-biased planar and 6D twists, tilts, NaN and
    huge twists, wrong lengths, protective stops and resumes, each held for 1-60 cycles."""
    n = 0
    while n < cycles:
        kind = rng.choice(["planar", "down", "tilt", "nan", "huge", "short", "stop", "resume", "zero"],
                          p=[0.2, 0.25, 0.15, 0.08, 0.08, 0.04, 0.06, 0.06, 0.08])
        if kind == "planar":
            tw = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), rng.uniform(-1.5, 1.5)])
        elif kind == "down":
            tw = np.concatenate([rng.uniform(-0.1, 0.1, 2), [rng.uniform(-0.3, 0.02)], rng.uniform(-0.5, 0.5, 3)])
        elif kind == "tilt":
            tw = np.concatenate([rng.uniform(-0.05, 0.05, 2), [rng.uniform(-0.1, 0.0)], rng.uniform(-2.0, 2.0, 3)])
        elif kind == "nan":
            tw = np.array([np.nan, 0.0, 0.0]) if rng.random() < 0.5 else np.full(6, np.nan)
        elif kind == "huge":
            tw = rng.uniform(-1.0, 1.0, 6) * 10.0 ** rng.uniform(1, 6)
            tw[2] = -abs(tw[2])
        elif kind == "short":
            tw = np.zeros(4)
        else:
            tw = np.zeros(3)
        for _ in range(int(rng.integers(1, 61))):
            yield kind, tw
            n += 1


@pytest.mark.parametrize("soft_floor", ["shipped", "overshooting"])
def test_no_servo_command_goes_below_the_table_top_under_random_faulty_twists(robot, soft_floor):
    """The table top is a hard limit: over seeded random twist sequences (downward-biased, NaN, huge, wrong-length,
    stops) starting with the tool on the table, the TCP of every command (forward kinematics of the commanded joints,
    the numpy reference chain) stays at or above `tcp_limit_m`, and every command is one the rig accepts (joint
    position and speed limits). 'overshooting': the soft floor zone off and its approach gain far too high, so the
    hard limit alone must hold."""
    cfg = load_named_motion()
    if soft_floor == "overshooting":
        cfg = cfg.model_copy(update={"floor_zone_m": 0.0, "floor_gain": 1000.0, "tcp_floor_m": cfg.tcp_limit_m})
    kin = UR5Kinematics(robot)
    lo, hi = np.array(robot.limits.position_min_rad), np.array(robot.limits.position_max_rad)
    v_lim = np.array(robot.limits.velocity_max_rad_s)
    lowest, overrides, statuses = math.inf, 0, set()
    for seed in range(3):
        rng = np.random.default_rng([seed, 26])
        motion = TwistMotion(robot, cfg)
        motion.reset(_state(_on_table(robot, 2.2e-4)))
        for action, tw in _random_faulty_twists(rng, 2500):
            if action == "stop":
                motion.stop()
            elif action == "resume":
                motion.resume()
            cmd = motion.step(tw)
            q = np.asarray(cmd.positions_rad)
            z = float(kin.tcp_pose(q)[2, 3])
            assert z >= cfg.tcp_limit_m, f"seed {seed}: TCP at {z * 1e3:.4f} mm after a {action} twist"
            assert np.all(q >= lo) and np.all(q <= hi) and np.all(np.abs(cmd.velocities_rad_s) <= v_lim)
            lowest = min(lowest, z)
            statuses.add(motion.status)
        overrides += motion.floor_overrides
    assert lowest < cfg.tcp_limit_m + 1e-4  # the sequences did drive the TCP onto the limit
    if soft_floor == "overshooting":
        assert overrides > 0 and MotionStatus.FLOOR in statuses  # the hard limit bound, and said so


def test_hard_limit_leaves_commands_above_it_untouched(robot):
    """On the table (the soft floor's zone), planar case4-like twists never reach the hard limit: no override, and the
    command stream is the same as with the limit far away (bit for bit)."""
    cfg = load_named_motion()
    q0 = _on_table(robot, 2.2e-4)
    twists = [(0.08, 0.0, 0.6), (0.0, 0.0, 0.0), (-0.05, 0.06, -0.6), (0.06, 0.06, 0.0), (-0.06, -0.06, 0.6)]
    streams = []
    for limit in (cfg.tcp_limit_m, -1.0):
        motion = TwistMotion(robot, cfg.model_copy(update={"tcp_limit_m": limit}))
        motion.reset(_state(q0))
        streams.append([motion.step(np.array(tw)) for tw in twists for _ in range(50)])
        assert motion.floor_overrides == 0
    for a, b in zip(*streams):
        assert np.array_equal(a.positions_rad, b.positions_rad) and np.array_equal(a.velocities_rad_s, b.velocities_rad_s)


def test_projection_lifts_a_command_onto_the_limit_and_removes_its_downward_speed(robot):
    """A straight-down 6D twist with the soft floor off: the commands stop at the limit (within 1 µm above it), the
    status says FLOOR while the limit binds, the commanded joint velocity no longer moves the TCP down (Jacobian), and
    the TCP still follows the horizontal part of the twist."""
    cfg = load_named_motion().model_copy(update={"floor_zone_m": 0.0, "floor_gain": 1000.0, "tcp_floor_m": 1e-5})
    motion = TwistMotion(robot, cfg)
    q0 = _on_table(robot, 2e-3)
    motion.reset(_state(q0))
    kin = motion.kinematics
    x0 = kin.tcp_pose(q0)[0, 3]
    for _ in range(500):
        cmd = motion.step(np.array([0.02, 0.0, -0.1, 0.0, 0.0, 0.0]))
    T, J = kin.tcp_pose_and_jacobian(cmd.positions_rad)
    assert cfg.tcp_limit_m <= T[2, 3] < cfg.tcp_limit_m + 1e-6
    assert (J @ cmd.velocities_rad_s)[2] > -1e-9
    assert motion.floor_overrides > 0 and motion.status is MotionStatus.FLOOR
    assert T[0, 3] - x0 > 0.01  # it went on along x


def test_a_start_below_the_limit_never_goes_lower(robot):
    """Reset with the TCP under the limit (a state a fault left): no command goes lower than the one before it."""
    cfg = load_named_motion()
    motion = TwistMotion(robot, cfg)
    motion.reset(_state(_on_table(robot, -5e-4)))
    z = [float(motion.kinematics.tcp_pose(motion.step(np.array([0.05, 0.0, -0.2, 0.0, 0.3, 0.0])).positions_rad)[2, 3])
         for _ in range(300)]
    assert z[0] >= -5e-4 - 1e-12 and all(b >= min(a, cfg.tcp_limit_m) - 1e-12 for a, b in zip(z, z[1:]))


def test_hard_limit_must_not_be_above_the_soft_floor(tmp_path):
    """A limit above the soft floor would have the floor steer the TCP into it: a one-line config error naming both."""
    from coiler.core.errors import ConfigError

    path = tmp_path / "motion.yaml"
    path.write_text("tcp_floor_m: 1.0e-5\ntcp_limit_m: 2.0e-5\n")
    with pytest.raises(ConfigError) as info:
        load(MotionConfig, path)
    assert str(path) in str(info.value) and "tcp_limit_m" in str(info.value) and "tcp_floor_m" in str(info.value)
    assert "\n" not in str(info.value)
    path.write_text("tcp_limit_m: 1.0e-5\n")  # at the shipped floor's 2e-5 and below: fine
    assert load(MotionConfig, path).tcp_limit_m == 1e-5

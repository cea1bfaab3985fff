"""SimRig: the Rig / GroundTruth interfaces, determinism, refused commands, time keeping, occlusion, bad configs."""

import math

import numpy as np
import pytest

from coiler.cli import main
from coiler.core.errors import CoilerError, ConfigError
from coiler.core.interfaces import GroundTruth, Rig
from coiler.core.types import JointCommand
from sim_rig.config import RigConfig, load_rig_config
from sim_rig.rig import SimRig


@pytest.fixture(scope="module")
def rig():
    r = SimRig.from_names("fiber_0p6")
    r.reset(0)
    yield r
    r.close()


def _tcp_velocity_command(rig, v_xy):
    """Servo command moving the TCP with planar velocity v_xy (m/s), tool orientation fixed, via the Jacobian:
    the setpoint one servo period ahead (servoj semantics) with its joint velocity."""
    js = rig.joint_state()
    jac = rig.arm.jacobian(js.positions_rad)
    qd = np.linalg.solve(jac, np.array([v_xy[0], v_xy[1], 0.0, 0.0, 0.0, 0.0]))
    return JointCommand(js.positions_rad + qd / rig.robot_config.servo_hz, qd)


def test_satisfies_the_interfaces(rig):
    assert isinstance(rig, Rig) and isinstance(rig, GroundTruth)


def test_reset_puts_the_gripper_at_the_fiber_end_tool_down(rig):
    rig.reset(3)
    truth = rig.truth()
    assert truth.time_s == 0.0 and rig.time_s() == 0.0
    assert truth.keypoints_m.shape == (13, 3) and truth.fiber_nodes_m.shape[1] == 3
    assert np.linalg.norm(truth.keypoints_m[-1] - truth.gripper.position_m) < 5e-4
    assert np.linalg.norm(truth.keypoints_m[0] - [0.0, 0.0, 0.0005]) < 1e-3  # first marker at the clip
    t = rig.arm.tcp_transform()
    assert t[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.9999  # tool z points down
    assert abs(truth.gripper.position_m[2] - 0.0005) < 2e-4  # at table height (fiber radius)
    frame = rig.capture()
    assert frame.timestamp_s == 0.0 and frame.rgb.shape == (480, 640, 3)


def test_refuses_commands_outside_limits_and_never_clips(rig):
    rig.reset(0)
    q0 = rig.joint_state().positions_rad
    refused0 = rig.stats["refused_commands"]
    bad = [
        JointCommand(q0 + np.array([0, 0, 10.0, 0, 0, 0]), np.zeros(6)),  # elbow beyond +-pi
        JointCommand(q0.copy(), np.array([0, 0, 0, 0, 0, 4.0])),  # faster than 180 deg/s
        JointCommand(q0 + np.array([0.5, 0, 0, 0, 0, 0]), np.zeros(6)),  # a jump the arm cannot make
        JointCommand(np.full(6, np.nan), np.zeros(6)),
        JointCommand(q0[:5], np.zeros(5)),
        JointCommand(None, "fast"),
    ]
    for cmd in bad:
        assert rig.command(cmd) is False
    assert rig.stats["refused_commands"] == refused0 + len(bad)
    rig.advance(0.1)
    assert np.array_equal(rig.joint_state().positions_rad, q0)  # nothing moved
    qd = np.array([0.1, 0, 0, 0, 0, 0])
    assert rig.command(JointCommand(q0, qd)) is True
    rig.advance(0.02)
    moved = rig.joint_state().positions_rad - q0
    period = 1.0 / rig.robot_config.servo_hz  # servoj: at q0 one period after receipt, then on with 0.1 rad/s
    assert moved[0] == pytest.approx(0.1 * (0.02 - period), abs=1e-9)
    assert rig.arm.joint_positions()[0] - q0[0] <= moved[0]  # the drawn/physics arm is at the last step, not later


def test_advance_keeps_the_remainder_and_holds_after_timeout(rig):
    rig.reset(0)
    for _ in range(10):
        rig.advance(0.01)
    assert rig.stats["physics_steps"] == round(0.1 * rig.config.physics_hz) and rig.time_s() == pytest.approx(0.1)
    for _ in range(100):
        rig.advance(0.003)
    assert rig.stats["physics_steps"] == int(math.floor(0.4 * rig.config.physics_hz + 1e-6))
    # a command with a velocity, then silence: the arm moves for command_timeout_s only, then holds
    q0 = rig.joint_state().positions_rad
    assert rig.command(JointCommand(q0, np.array([0.2, 0, 0, 0, 0, 0])))
    rig.advance(0.5)
    moved = rig.joint_state().positions_rad[0] - q0[0]
    assert moved == pytest.approx(0.2 * (rig.config.command_timeout_s - 1.0 / rig.robot_config.servo_hz), rel=1e-6)
    assert rig.stats["held_steps"] > 0


def test_same_seed_same_world_after_motion():
    cfg = load_rig_config().model_copy(update={"randomize": True})
    traces = []
    for seed in (7, 7, 8):
        with SimRig.from_names("fiber_0p6", rig_config=cfg) as r:
            r.reset(seed)
            for k in range(250):  # 0.5 s of 500 Hz commands: drag the end in -x, ramping up to 0.1 m/s
                r.command(_tcp_velocity_command(r, (-0.1 * min(1.0, k / 50), 0.0)))
                r.advance(0.002)
            t = r.truth()
            traces.append((t.keypoints_m.copy(), t.fiber_nodes_m.copy(), t.extra["friction"], t.extra["max_joint_gap_m"]))
    assert np.array_equal(traces[0][0], traces[1][0]) and np.array_equal(traces[0][1], traces[1][1])
    assert traces[0][2] == traces[1][2] and traces[0][2] != traces[2][2]
    assert traces[0][3] < 1e-4  # the fiber stays joined, the gripper clamp holds
    assert np.all(np.isfinite(traces[0][0]))


def test_reset_of_the_same_rig_repeats_exactly(rig):
    runs = []
    for _ in range(2):
        rig.reset(11)
        for k in range(100):
            rig.command(_tcp_velocity_command(rig, (0.05 * min(1.0, k / 50), 0.0)))
            rig.advance(0.002)
        runs.append(rig.truth().fiber_nodes_m.copy())
    assert np.array_equal(runs[0], runs[1])


def test_dragged_end_follows_the_tcp(rig):
    rig.reset(0)
    start = rig.truth().keypoints_m[-1].copy()
    servo = 1.0 / rig.robot_config.servo_hz
    for k in range(int(round(1.2 / servo))):  # servo-rate commands: ramp to 0.1 m/s at 1 m/s², cruise; 1.2 s
        rig.command(_tcp_velocity_command(rig, (0.0, -0.1 * min(1.0, k * servo / 0.1))))
        rig.advance(servo)
    t = rig.truth()
    assert np.linalg.norm(t.keypoints_m[-1] - t.gripper.position_m) < 1e-3
    assert t.keypoints_m[-1][1] - start[1] == pytest.approx(-0.115, abs=0.002)
    assert t.extra["max_joint_gap_m"] < 1e-4


def test_the_arm_occludes_markers(rig):
    rig.reset(0)
    truth = rig.truth()
    marker = truth.keypoints_m[6]
    # put the flange on the camera ray through a middle marker, 0.3 m up (drawing only, no physics step)
    from sim_rig.ur5 import tool_down_quaternion

    cam = np.asarray(rig.camera_config.position_m)
    flange = marker + (cam - marker) * (0.3 - marker[2]) / (cam[2] - marker[2])
    tcp = flange + np.diag([1.0, -1.0, -1.0]) @ rig.arm.tcp_offset_m  # tool down, yaw 0
    q, err, _ = rig.arm.solve_ik(tcp, tool_down_quaternion(0.0))
    assert err < 1e-5
    saved = rig.arm.joint_positions()
    rig.arm.set_joint_state(q)
    frame = rig.capture()
    rig.arm.set_joint_state(saved)
    uv = rig.camera.project(marker[None, :])[0]
    u, v = int(round(uv[0])), int(round(uv[1]))
    true_depth = (rig.camera.rotation_tc @ marker + rig.camera.translation_tc_m)[2]
    assert frame.depth_m[v, u] < true_depth - 0.1  # something (the arm) is in front of the marker
    assert not (frame.rgb[v, u, 0] > 150 and frame.rgb[v, u, 1] < 60)  # and the red bead is not seen


def test_unreachable_layout_is_a_clear_error(rig):
    with pytest.raises(CoilerError, match="not reachable"):
        rig.reset(0, layout_m=np.array([[0.0, 0.0], [0.0, -0.6]]))


@pytest.mark.parametrize(
    "body, fragment",
    [
        ("settle_s: -1\n", "field 'settle_s'"),
        ("table_colour: red\n", "unknown key 'table_colour'"),
        ("solver_iterations: many\n", "field 'solver_iterations'"),
        ("fiber_model:\n  segments: 1\n", "field 'fiber_model.segments'"),
        ("table_size_m: [0.0, 1.0]\n", "table_size_m"),
    ],
)
def test_bad_rig_config_is_one_line_error(tmp_path, body, fragment):
    path = tmp_path / "rig.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load_rig_config(path)
    assert str(path) in str(info.value) and fragment in str(info.value) and "\n" not in str(info.value)


def test_shipped_rig_config_loads():
    cfg = load_rig_config()
    assert isinstance(cfg, RigConfig) and cfg.physics_hz == cfg.fiber_model.physics_hz


def test_demo_with_unknown_fiber_exits_2(capsys):
    assert main(["demo", "--fiber", "fiber_9", "--json"]) == 2
    err = capsys.readouterr().err
    assert "unknown fiber 'fiber_9'" in err and len(err.strip().splitlines()) == 1

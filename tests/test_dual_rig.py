"""DualArmRig (the two-arm cell): interfaces, deterministic reset, the hanging fiber against the catenary, both arms'
commands within and beyond the limits, 6-DOF grip, slip, ground truth, bad configs."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from coiler.core.config import validate
from coiler.core.errors import CoilerError, ConfigError
from coiler.core.interfaces import GroundTruth, Rig
from coiler.core.types import JointCommand
from coiler.dual_rig_motion import arm_servo_command
from sim_rig.dual import DualArmRig, catenary_sag_m, touching_catenary_points
from sim_rig.dual_config import DualRigConfig, DualRobotConfig, load_dual_rig_config, load_dual_robot_config
from sim_rig.rig import SimRig


@pytest.fixture(scope="module")
def rig():
    r = DualArmRig.from_names("fiber_0p6")
    r.reset(0)
    yield r
    r.close()


def _drive(rig, seconds, velocity_fn):
    """Stream 500 Hz setpoints moving each TCP by velocity_fn(i, t) -> (v (3,), w (3,)) (table frame); returns refusals."""
    dt = 1.0 / rig.robots.arms[0].servo_hz
    refused = 0
    for k in range(int(round(seconds / dt))):
        cmds = []
        for i, (arm, js) in enumerate(zip(rig.arms, rig.joint_states())):
            t = arm.tcp_transform(js.positions_rad)
            v, w = velocity_fn(i, k * dt)
            rot = Rotation.from_rotvec(np.asarray(w) * dt).as_matrix() @ t[:3, :3]
            cmds.append(arm_servo_command(arm, js.positions_rad, t[:3, 3] + np.asarray(v) * dt, rot, dt))
        refused += not rig.command_arms(cmds)
        rig.advance(dt)
    return refused


def test_interfaces():
    with DualArmRig.from_names("fiber_0p6") as r:
        assert isinstance(r, Rig) and isinstance(r, GroundTruth) and r.arm_count == 2
        assert not hasattr(r, "joint_state")  # one joint state per arm, not one
    with SimRig.from_names("fiber_0p6") as s:  # the planar cell: the same interface with one arm (and one-arm helpers)
        assert isinstance(s, Rig) and hasattr(s, "joint_state") and s.arm_count == 1


def test_fiber_hangs_like_a_catenary_between_the_grippers(rig):
    truth = rig.truth()
    nodes, d = truth.fiber_nodes_m, rig.fiber_config.diameter_m
    start, end = rig.grip_points_m()
    # both ends at the grip points (clamped), markers 0 and 12 held there
    assert np.allclose(truth.keypoints_m[0], start, atol=1e-4) and np.allclose(truth.keypoints_m[-1], end, atol=1e-3)
    assert max(truth.extra["clamp_errors_m"]) < 1e-4 and not rig.slipped_arms()
    # a 0.6 m fiber with EI = 1.2e-4 N m² over 0.4 m: its bending length (EI / (rho A g))^(1/3) = 0.10 m is small
    # against the length, so it sags nearly like the catenary of its length (measured 197.9 vs 201.1 mm)
    sag = float(start[2] - nodes[:, 2].min())
    expected = catenary_sag_m(rig.fiber_config.length_m, float(np.linalg.norm(end - start)))
    assert abs(sag - expected) < 0.05 * expected, (sag, expected)
    assert nodes[:, 2].min() > d  # clear of the table
    lowest = int(np.argmin(nodes[:, 2]))
    assert abs(nodes[lowest, 0] - 0.5 * (start[0] + end[0])) < 0.03  # symmetric
    assert truth.extra["self_clearance_m"] > 0.01


def test_long_fiber_lies_partly_on_the_table():
    with DualArmRig.from_names("fiber_1p0") as r:
        r.reset(0)
        nodes = r.truth().fiber_nodes_m
        r_m = 0.5 * r.fiber_config.diameter_m
        # laid with 11 cm on the table, it settles touching it (its bending stiffness lifts the rest: measured the lowest
        # node 0.49 mm up, its neighbours 5.5 mm)
        assert 0.0 < nodes[:, 2].min() < r_m + 5e-4
        assert max(r.clamp_errors_m()) < 1e-4
    pts = touching_catenary_points(np.array([0, 0, 0.4]), np.array([0.4, 0, 0.4]), 1.0, 0.0)
    assert np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)) == pytest.approx(1.0, rel=1e-3)
    with pytest.raises(CoilerError, match="too long"):
        touching_catenary_points(np.array([0, 0, 0.1]), np.array([0.4, 0, 0.1]), 1.0, 0.0)


def test_reset_is_deterministic_per_seed():
    cfg = load_dual_rig_config().model_copy(update={"randomize": True})
    out = []
    for seed in (5, 5, 6):
        with DualArmRig.from_names("fiber_0p6", rig_config=cfg) as r:
            r.reset(seed)
            _drive(r, 0.2, lambda i, t: ((0.0, 0.0, 0.05 if i else -0.05), (0.0, 0.0, 0.0)))
            tr = r.truth()
            out.append((tr.fiber_nodes_m, tr.extra["friction"], tr.extra["stiffness_scale"], tr.extra["marker_arclengths_m"]))
    assert np.array_equal(out[0][0], out[1][0]) and out[0][1:3] == out[1][1:3] and np.array_equal(out[0][3], out[1][3])
    assert out[0][1:3] != out[2][1:3]


def test_both_arms_move_in_6dof_and_the_fiber_ends_follow(rig):
    rig.reset(0)
    before = rig.tcp_poses()
    # arm 0 rises and rolls about the span, arm 1 moves sideways and yaws: 0.3 s at 5 cm/s and 1 rad/s
    refused = _drive(rig, 0.3, lambda i, t: (((0.0, 0.0, 0.05), (1.0, 0.0, 0.0)) if i == 0 else ((0.0, 0.05, 0.0), (0.0, 0.0, 1.0))))
    assert refused == 0
    after = rig.tcp_poses()
    assert after[0].position_m[2] - before[0].position_m[2] == pytest.approx(0.015, abs=2e-3)
    assert after[1].position_m[1] - before[1].position_m[1] == pytest.approx(0.015, abs=2e-3)
    for b, a, axis in ((before[0], after[0], 0), (before[1], after[1], 2)):
        rel = Rotation.from_quat(a.quaternion_xyzw) * Rotation.from_quat(b.quaternion_xyzw).inv()
        assert rel.as_rotvec()[axis] == pytest.approx(0.3, abs=0.03)
    # the clamped ends follow the TCPs in position and orientation (the end frames turn with the tools)
    assert max(rig.clamp_errors_m()) < 2e-4
    truth = rig.truth()
    assert [g.position_m.tolist() for g in truth.grippers] == [a.position_m.tolist() for a in after]
    assert np.allclose(truth.gripper.position_m, after[0].position_m)
    start_q = rig.fiber.start_pose_world()[1]
    grip_q = Rotation.from_quat(after[0].quaternion_xyzw)
    g0 = Rotation.from_matrix(np.array(rig._grasp_rows[0])[:, :3])
    assert ((grip_q * g0).inv() * Rotation.from_quat(start_q)).magnitude() < math.radians(1.0)


def test_out_of_limit_commands_are_refused_and_nothing_moves(rig):
    rig.reset(0)
    states = rig.joint_states()
    ok = [JointCommand(s.positions_rad.copy(), np.zeros(6)) for s in states]
    assert rig.command_arms(ok)
    far = states[1].positions_rad.copy()
    far[2] = 3.3  # elbow beyond ±π
    fast = np.zeros(6)
    fast[0] = 4.0  # above 3.1416 rad/s
    nan = states[0].positions_rad.copy()
    nan[3] = np.nan
    refused0 = rig.stats["refused_commands"]
    for cmds in ([ok[0], JointCommand(far, np.zeros(6))],
                 [JointCommand(states[0].positions_rad, fast), ok[1]],
                 [JointCommand(nan, np.zeros(6)), ok[1]],
                 [ok[0]],
                 [ok[0], JointCommand(np.zeros(5), np.zeros(5))]):
        assert not rig.command_arms(cmds)
    assert rig.stats["refused_commands"] - refused0 == 5
    rig.advance(0.1)
    for before, after in zip(states, rig.joint_states()):
        assert np.allclose(before.positions_rad, after.positions_rad)


def test_pulling_the_fiber_beyond_its_length_slips_in_a_gripper(rig):
    rig.reset(0)
    # hold: no slip
    _drive(rig, 0.2, lambda i, t: ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert not rig.slipped_arms()
    # both grippers apart along the span at 0.1 m/s for 1.4 s: span 0.40 -> 0.68 m > the 0.6 m fiber
    _drive(rig, 1.4, lambda i, t: ((0.1 if i else -0.1, 0.0, 0.0), (0.0, 0.0, 0.0)))
    errors = rig.clamp_errors_m()
    assert rig.slipped_arms() and max(errors) > 0.02, errors
    assert rig.truth().extra["clamp_errors_m"] == errors


def test_bad_configs_are_one_line_errors(tmp_path):
    arms = load_dual_robot_config().model_dump()["arms"]
    with pytest.raises(ConfigError, match="expected 2 arms"):
        validate(DualRobotConfig, {"arms": arms[:1]}, "robot_dual.yaml")
    with pytest.raises(ConfigError, match="self_collision"):
        validate(DualRigConfig, {"fiber_model": {"self_collision": False}}, "rig_dual.yaml")
    bad = tmp_path / "rig_dual.yaml"
    bad.write_text("span_m: 0.7\n")
    with DualArmRig.from_names("fiber_0p6", rig_config=bad) as r, pytest.raises(CoilerError, match="span"):
        r.reset(0)
    far = tmp_path / "far.yaml"
    far.write_text("span_center_m: [0.0, 1.5]\n")
    with DualArmRig.from_names("fiber_0p6", rig_config=far) as r, pytest.raises(CoilerError, match="cannot reach"):
        r.reset(0)


def test_bench_rig_dual_prints_its_figures(capsys):
    import json

    from coiler.cli import main

    assert main(["bench", "rig", "--cell", "dual", "--seconds", "0.3", "--frames", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["cell"] == "dual" and out["real_time_factor"] > 0 and out["render_ms_median"] > 0
    assert out["refused_commands"] == 0 and out["max_clamp_error_mm"] < 2.0 and out["min_self_clearance_mm"] > -0.1
    assert main(["bench", "rig", "--cell", "triple", "--json"]) == 2

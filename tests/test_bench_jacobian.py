"""`coiler bench jacobian`: the finite-difference Jacobian and the group figures on plants with a known answer (an
analytic plant, and the planar rig's gripper-held marker, which moves with the TCP), and the rig's state going back."""

import json

import numpy as np
import pytest

from coiler.bench.jacobian import GROUPS, RigPlant, TwistPlant, compare_groups, fd_jacobian, summarise
from coiler.cli import main


class LinearPlant:
    """x⁺ = x + dt·(f + B·u + ½·uᵀQu·1): its Jacobian at the command u0 is B + 1·(Q·u0)ᵀ, which central differences
    give exactly at any step (the plant is quadratic in u)."""

    def __init__(self, B: np.ndarray, dt_s: float = 0.1, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.B, self.dt_s = B, dt_s
        self.f = rng.normal(size=B.shape[0])
        self.Q = np.diag(rng.uniform(1.0, 3.0, B.shape[1]))
        self.x = rng.normal(size=B.shape[0])
        self.ticks = 0

    def save(self):
        return self.x.copy()

    def restore(self, state) -> None:
        self.x = state.copy()

    def tick(self, u):
        self.ticks += 1
        self.x = self.x + self.dt_s * (self.f + self.B @ u + 0.5 * (u @ self.Q @ u))
        return self.x.copy()


def test_finite_differences_give_the_linear_plants_jacobian_in_velocity_per_unit_twist():
    rng = np.random.default_rng(1)
    B = rng.normal(size=(39, 12))
    plant = LinearPlant(B)
    before = plant.x.copy()
    u0 = rng.normal(scale=0.05, size=12)
    J = fd_jacobian(plant, u0, np.full(12, 0.01))
    want = B + np.outer(np.ones(39), plant.Q @ u0)
    np.testing.assert_allclose(J, want, rtol=0, atol=1e-9)  # per unit twist, not per tick (dt = 0.1 s divided out)
    np.testing.assert_array_equal(plant.x, before)  # the plant is left in its state
    assert plant.ticks == 2 * 12  # one forward and one backward tick per component
    np.testing.assert_allclose(fd_jacobian(plant, u0, np.full(12, 0.2)), want, atol=1e-9)  # any step (quadratic)
    np.testing.assert_allclose(fd_jacobian(plant, np.zeros(12), np.full(12, 0.01)), B, atol=1e-9)


def test_the_group_figures_of_models_with_a_known_error():
    rng = np.random.default_rng(2)
    J_rig = rng.normal(size=(39, 12))
    groups = GROUPS["dual"]
    model = J_rig.copy()
    model[:, groups["arm0_rotation"]] *= 0.25  # a quarter of the rotation gain on arm 0
    model[:, groups["arm1_translation"]] *= -1.0  # arm 1 translates the wrong way
    figures = compare_groups(model, J_rig, groups)
    assert figures["arm0_translation"]["norm_ratio"] == pytest.approx(1.0)
    assert figures["arm0_translation"]["cosine"] == pytest.approx(1.0)
    assert figures["arm0_rotation"]["norm_ratio"] == pytest.approx(0.25)
    assert figures["arm0_rotation"]["cosine"] == pytest.approx(1.0)  # right direction, too small
    assert figures["arm1_translation"]["norm_ratio"] == pytest.approx(1.0)
    assert figures["arm1_translation"]["cosine"] == pytest.approx(-1.0)
    block = J_rig[:, groups["arm1_rotation"]]
    ortho = rng.normal(size=block.shape)
    ortho -= np.sum(ortho * block) / np.sum(block * block) * block  # orthogonal to the rig's block (Frobenius)
    model[:, groups["arm1_rotation"]] = ortho
    assert compare_groups(model, J_rig, groups)["arm1_rotation"]["cosine"] == pytest.approx(0.0, abs=1e-12)
    # through the whole measurement: a model 0.5·B of a linear plant B
    plant = LinearPlant(J_rig, seed=3)
    J = fd_jacobian(plant, np.zeros(12), np.full(12, 0.01))
    row = summarise([compare_groups(0.5 * J_rig, J, groups)])
    for g in groups:
        assert row[g]["norm_ratio_median"] == pytest.approx(0.5, abs=1e-4)
        assert row[g]["cosine_median"] == pytest.approx(1.0, abs=1e-4)


def test_the_planar_rigs_jacobian_moves_the_gripper_held_marker_with_the_tcp_and_restores_the_rig():
    from coiler.core.config import config_root, load
    from coiler.servo import OneArmMotion, stream_twist
    from controllers.config import MotionConfig
    from controllers.motion import TwistMotion
    from sim_rig.rig import SimRig

    with SimRig.from_names("fiber_0p6") as rig:
        rig.reset(0)
        motion = TwistMotion(rig.robot_config, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
        motion.reset(rig.joint_state())
        for _ in range(3):
            stream_twist(rig, motion, np.array([0.02, 0.01, 0.1]), 50, 0.002)
        plant = RigPlant(rig, OneArmMotion(motion), 50, 0.002, 2, 0.1)  # the loop's form: one command per arm
        before = rig.truth().keypoints_m.copy()
        u0, steps = np.array([0.03, -0.01, 0.2]), np.array([0.005, 0.005, 0.05])
        J = fd_jacobian(plant, u0, steps)
        np.testing.assert_array_equal(rig.truth().keypoints_m, before)  # the rig is back where it was
        np.testing.assert_array_equal(fd_jacobian(plant, u0, steps), J)  # and the measurement repeats exactly
        # independent truth: the TCP's own one-tick response to the commanded twist (the motion generator and the
        # arm's kinematics alone); the last marker is held by the gripper, so under a pure translation it moves as the TCP
        state = motion.snapshot()
        tcp = []
        for sign in (1.0, -1.0):
            motion.restore(state)
            for _ in range(50):
                cmd = motion.step(u0 + sign * np.array([steps[0], 0.0, 0.0]))
            tcp.append(motion.kinematics.tcp_pose(cmd.positions_rad)[:2, 3])
        motion.restore(state)
        # at the twist level the TCP follows the twist exactly: the held marker moves at the TCP's velocity
        J_twist = fd_jacobian(TwistPlant(rig, OneArmMotion(motion), 50, 0.002, 2, 0.1), u0, steps)
        np.testing.assert_array_equal(rig.truth().keypoints_m, before)
        plant.free()
    J_tcp = (tcp[0] - tcp[1]) / (2 * steps[0] * 0.1)
    assert 0.3 < J_tcp[0] < 1.0  # the shaped twist reaches part of a step within one tick (jerk limits)
    np.testing.assert_allclose(J[-2:, 0], J_tcp, atol=0.02 * abs(J_tcp[0]))
    np.testing.assert_allclose(J[:2, :], 0.0, atol=1e-4)  # the clipped end does not move (float32 physics: ~1e-6)
    np.testing.assert_allclose(J_twist[-2:, :2], np.eye(2), atol=0.02)
    np.testing.assert_allclose(J_twist[:2, :], 0.0, atol=1e-4)


def test_the_bench_reports_every_group_of_every_model(capsys):
    code = main(["bench", "jacobian", "--cell", "planar", "--tasks", "case1", "--ticks", "2", "--every", "1",
                 "--models", "fkm,pignn", "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and out["states"] == 2 and out["step_check"]["states"] == 1
    for name in ("fkm", "pignn"):
        assert out["models"][name]["states"] == 2
        for g in ("translation", "rotation"):
            row = out["models"][name]["groups"][g]
            assert row["norm_ratio_median"] > 0 and -1.0 <= row["cosine_median"] <= 1.0
    assert out["rig"]["groups"]["translation"]["column_norm_median"] > 0


@pytest.mark.parametrize("argv, words", [
    (["--cell", "planar", "--tasks", "table1_a"], "table1_a"),
    (["--models", "no_such_model"], "no_such_model"),
    (["--h-linear", "0"], "--h-linear"),
])
def test_bad_bench_arguments_are_one_line_exit_2(capsys, argv, words):
    assert main(["bench", "jacobian", *argv, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]

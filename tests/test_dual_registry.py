"""The registry for a two-arm task (n_u = 12): online_learning and pure_physical build their two-arm versions (settings
from configs/controllers/*_dual.yaml), a planar-only controller is a one-line error, the planar entries are unchanged."""

import shutil
import sys

import numpy as np
import pytest

from coiler import controller_registry as reg
from coiler.core.config import config_root
from coiler.core.errors import ConfigError
from coiler.core.interfaces import Controller
from coiler.core.types import DUAL_N_U, DualControlTarget, Keypoints, Observation, Pose, SensorStatus
from coiler.tasks import Task, TaskConfig, load_task
from coiler.trial import load_mpc_config
from controllers.config import load_mpc_config as load_cell_mpc_config
from controllers.shape_controller import MpcShapeController as DualShapeController

BASES = np.array([[-0.60, 0.30, 0.0], [0.60, 0.30, 0.0]])
DOWN_Q = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def dual_task() -> Task:
    fiber = load_task("case1").fiber
    s = np.linspace(0.0, 1.0, fiber.n_markers)
    span = 0.95 * fiber.length_m  # straight, a little short of the fiber: every gap within the marker spacing
    target = np.c_[(s - 0.5) * span, np.full_like(s, 0.3), np.full_like(s, 0.4)]
    cfg = TaskConfig(name="dual_unit", fiber=fiber.name, dimension=3, target_m=target.tolist(), randomize_fiber=False)
    return Task(cfg, fiber, "tests/test_dual_registry.py")


def _ctx(task, mpc=None, **kw):
    return reg.ControllerContext(task, DUAL_N_U, mpc or load_mpc_config(realtime=False), **kw)


def _target(task):
    grips = task.config.target[[0, -1]]
    return DualControlTarget(task.config.target, task.config.weights, task.fiber.length_m,
                             tuple(Pose(g, DOWN_Q) for g in grips), BASES)


def _obs(task, history_len):
    X = task.config.target
    poses = tuple(Pose(g, DOWN_Q) for g in X[[0, -1]])
    return Observation.from_poses(Keypoints(X, np.ones(len(X)), SensorStatus.OK, 0.0), np.repeat(X[None], history_len, axis=0),
                           poses, np.zeros(DUAL_N_U), 0.0)


def test_online_learning_builds_its_two_arm_version_probing_all_12_directions(dual_task):
    built = reg.build("online_learning", _ctx(dual_task))
    ctrl = built.controller
    assert isinstance(ctrl, DualShapeController) and isinstance(ctrl, Controller)
    ctrl.reset(_target(dual_task))
    source = ctrl.source
    np.testing.assert_array_equal(source.probe_twist, np.tile([0.02, 0.02, 0.02, 0.2, 0.2, 0.2], 2))
    ticks = 2 * DUAL_N_U * source.probe_ticks
    probes = [ctrl.step(_obs(dual_task, ctrl.history_len)) for _ in range(ticks)]
    assert {d.status for d in probes} == {"probing"}
    directions = {int(np.flatnonzero(d.twist)[0]) for d in probes}
    assert directions == set(range(DUAL_N_U)) and all(np.count_nonzero(d.twist) == 1 for d in probes)
    after = ctrl.step(_obs(dual_task, ctrl.history_len))
    assert after.status == "ok" and after.twist.shape == (DUAL_N_U,) and np.all(np.isfinite(after.twist))
    # the loop's lockstep choice (no OSQP wall cap) carries over to the two-arm MPC config
    assert ctrl.mpc_config.osqp.time_limit_s == 0.0


def test_a_given_dual_mpc_config_is_used_and_the_step_must_match_the_loop(dual_task, tmp_path):
    mine = load_cell_mpc_config("mpc_dual", realtime=True).model_copy(update={"horizon": 4})
    ctrl = reg.build("online_learning", _ctx(dual_task, mpc=mine)).controller
    assert ctrl.mpc_config.horizon == 4
    configs = tmp_path / "configs"
    shutil.copytree(config_root(), configs)
    text = (configs / "controllers" / "mpc_dual.yaml").read_text().replace("dt_s: 0.1 ", "dt_s: 0.05 ")
    (configs / "controllers" / "mpc_dual.yaml").write_text(text)
    with pytest.raises(ConfigError, match=r"mpc_dual.yaml: field 'dt_s': 0.05 s, expected the loop period 0.1 s") as info:
        reg.build("online_learning", _ctx(dual_task, configs=configs))
    assert "\n" not in str(info.value)
    (configs / "controllers" / "online_learning_dual.yaml").write_text("probe_twist: [0.02, 0.02]\n")
    with pytest.raises(ConfigError, match=r"online_learning_dual.yaml: field 'probe_twist': expected 1, 6 \(used for both arms\) or 12"):
        reg.build("online_learning", _ctx(dual_task, configs=configs, mpc=mine))


def test_a_planar_only_controller_for_a_two_arm_task_is_a_one_line_error(dual_task, monkeypatch):
    name = "planar_only_unit"  # every shipped method has a two-arm version now: register one that has none
    monkeypatch.setitem(reg.CONTROLLERS, name, reg.ControllerEntry("planar only", reg.CONTROLLERS["online_learning"].build))
    with pytest.raises(ConfigError) as info:
        reg.build(name, _ctx(dual_task))
    msg = str(info.value)
    assert f"controller '{name}' is planar only" in msg and "\n" not in msg
    assert msg.endswith(", ".join(reg.dual_names())) and "pignn" in msg and "pure_physical" in msg


def test_pure_physical_plans_with_the_3d_rod_towards_a_shifted_target(dual_task):
    """The rod3d predictor behind the two-arm MPC: a target 2 cm further along +y (the whole fiber shifted) makes both
    grippers move along +y first, and nothing else much."""
    ctrl = reg.build("pure_physical", _ctx(dual_task)).controller
    assert isinstance(ctrl, DualShapeController) and type(ctrl.source.predictor).__name__ == "Rod3DPredictor"
    target = _target(dual_task)
    shifted = DualControlTarget(target.target_m + np.array([0.0, 0.02, 0.0]), target.weights, target.fiber_length_m,
                                target.start_grippers, target.base_positions_m)
    ctrl.reset(shifted)
    dec = ctrl.step(_obs(dual_task, ctrl.history_len))
    assert dec.status == "ok" and dec.twist.shape == (DUAL_N_U,)
    v = dec.twist.reshape(2, 6)
    assert np.all(v[:, 1] > 0.01)  # vy of both arms towards the target (the rate bound allows 0.04 m/s)
    assert np.all(np.abs(v[:, [0, 2]]) < 0.5 * v[:, [1]])


def test_pure_physical_without_the_3d_rod_is_a_one_line_error(dual_task, monkeypatch):
    monkeypatch.setitem(sys.modules, "controllers.rod3d", None)  # as if controllers/rod3d.py were absent
    with pytest.raises(ConfigError, match=r"needs the 3D rod predictor controllers/rod3d.py") as info:
        reg.build("pure_physical", _ctx(dual_task))
    assert "\n" not in str(info.value)


def test_planar_tasks_still_get_the_planar_controllers():
    task = load_task("case1")
    ctx = reg.ControllerContext(task, 3, load_mpc_config(realtime=False))
    assert not ctx.dual
    assert reg.resolve("online_learning", ctx) is reg.CONTROLLERS["online_learning"].build
    assert reg.resolve("online_learning") is reg.CONTROLLERS["online_learning"].build

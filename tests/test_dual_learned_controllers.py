"""The learned methods in the two-arm cell: pignn, no_physics, gnn_online_residual and fkm build their two-arm versions on
the shipped 3D models (chosen from the manifest by cell dual_two_arm and fiber length), their models are the two-arm
cell's (d = 3, n_u = 12) and plan a 12-D twist; a planar model given for a dual task is a one-line error."""

import numpy as np
import pytest

from coiler import controller_registry as reg
from coiler.core.errors import DataError
from coiler.core.types import DUAL_N_U, DualControlTarget, Keypoints, Observation, Pose, SensorStatus
from coiler.predictor.export import MODELS_DIR
from coiler.tasks import load_task
from coiler.trial import load_mpc_config
from controllers.shape_controller import MpcShapeController as DualShapeController

BASES = np.array([[-0.60, 0.30, 0.0], [0.60, 0.30, 0.0]])
DOWN_Q = np.array([1.0, 0.0, 0.0, 0.0])  # tool z down


@pytest.fixture(scope="module")
def task():
    return load_task("table1_a")  # the suite's untrained 0.6 m fiber: the nominal fiber_0p6 models fit its length


def _hanging(task):
    """(13, 3) a fiber hanging between grippers 0.4 m apart at 0.4 m (the tasks' start)."""
    s = np.linspace(0.0, 1.0, task.fiber.n_markers)
    return np.c_[0.4 * (s - 0.5), np.full_like(s, 0.3), 0.4 - 0.2 * np.sin(np.pi * s)]


def _ctx(task, **kw):
    return reg.ControllerContext(task, DUAL_N_U, load_mpc_config(realtime=False), **kw)


@pytest.mark.parametrize("name, variant", [("pignn", "pignn"), ("no_physics", "no_physics"),
                                           ("gnn_online_residual", "no_physics")])
def test_learned_controllers_build_on_the_shipped_3d_models_and_plan_twelve_inputs(task, name, variant):
    built = reg.build(name, _ctx(task))
    ctrl = built.controller
    assert isinstance(ctrl, DualShapeController)
    source = ctrl.source
    predictor = (source.base if name == "gnn_online_residual" else source).predictor
    if name == "gnn_online_residual":
        np.testing.assert_array_equal(source.scale, np.tile([0.02, 0.02, 0.02, 0.2, 0.2, 0.2], 2))
    assert (predictor.N, predictor.d, predictor.n_u) == (13, 3, 12)
    assert predictor.metadata["physics_loss"] is (variant == "pignn")
    assert built.info["model"] == str(reg.model_file(name, task))
    assert reg.task_cell(task) == "dual_two_arm"
    X = _hanging(task)
    # the learned Jacobian: each end marker is held by its gripper, so it moves along that arm's linear twist, by the
    # fraction of the command the jerk-limited motion reaches in the first tick from rest (~0.25-0.35 in the data)
    f0, J = predictor.jacobian(np.repeat(X[None], predictor.m + 1, axis=0), np.zeros(12))
    assert f0.shape == (13, 3) and J.shape == (39, 12)
    for marker, arm in ((0, 0), (12, 1)):
        block = J[3 * marker:3 * marker + 3, 6 * arm:6 * arm + 3]
        diag = np.diag(block)
        assert np.all(diag > 0.15) and np.all(diag < 1.2)
        assert np.abs(block - np.diag(diag)).max() < 0.5 * diag.min()
        # the other arm barely moves this end (exactly 0 physically; the shipped models leak at most 0.14 of the own
        # gain; the first ones, on data where both arms always moved together, up to 0.61)
        other = J[3 * marker:3 * marker + 3, 6 * (1 - arm):6 * (1 - arm) + 3]
        assert np.all(np.abs(np.diag(other)) < 0.3 * diag)
    target = X + np.array([0.0, 0.02, 0.0])
    ctrl.reset(DualControlTarget(target, np.ones(13), task.fiber.length_m,
                                 tuple(Pose(g, DOWN_Q) for g in X[[0, -1]]), BASES))
    obs = Observation.from_poses(Keypoints(X, np.ones(13), SensorStatus.OK, 0.0), np.repeat(X[None], ctrl.history_len, axis=0),
                          tuple(Pose(g, DOWN_Q) for g in X[[0, -1]]), np.zeros(12), 0.0)
    dec = ctrl.step(obs)
    assert dec.status == "ok" and dec.twist.shape == (12,) and np.all(np.isfinite(dec.twist))
    assert np.all(dec.twist.reshape(2, 6)[:, 1] > 0.005)  # a target 2 cm further along +y: both grippers go +y


def test_fkm_builds_on_the_3d_fit_when_shipped(task):
    if not any(p.name.startswith("fkm_") and p.stem.endswith("_dual") for p in MODELS_DIR.glob("*.npz")):
        pytest.skip("no two-arm fit-fkm model shipped")
    built = reg.build("fkm", _ctx(task))
    assert isinstance(built.controller, DualShapeController)
    assert built.controller.source.J.shape == (39, 12)


def test_a_planar_model_for_a_dual_task_is_a_one_line_error(task):
    with pytest.raises(DataError) as info:
        reg.build("pignn", _ctx(task, model_path=MODELS_DIR / "pignn_fiber_0p6.pt"))
    assert "\n" not in str(info.value)


def test_planar_tasks_still_select_the_planar_models():
    planar = load_task("case1")
    assert reg.task_cell(planar) == "planar_one_arm"
    assert reg.model_file("pignn", planar).name == "pignn_fiber_0p6.pt"


def test_bench_predictor_for_the_dual_cell_times_the_shipped_3d_model(capsys):
    import json

    from coiler.cli import main

    assert main(["bench", "predictor", "--cell", "dual", "--iterations", "3", "--warmup", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (out["cell"], out["d"], out["n_u"], out["jacobian_target_ms"]) == ("dual", 3, 12, 2.0)
    assert out["model"].endswith("pignn_fiber_0p6_dual.pt") and out["forward_ms_median"] > 0


def test_eval_model_defaults_to_the_dual_models_for_a_two_arm_dataset():
    from types import SimpleNamespace

    from coiler.core.types import DUAL_TWIST
    from coiler.predictor.dataset import DatasetMeta
    from coiler.predictor.dual_collect import dual_control_layout
    from coiler.predictor.eval_study import default_model

    meta = DatasetMeta(N=13, d=3, n_u=12, dt_s=0.1, fixed_nodes=(), control_layout=dual_control_layout(13),
                       control_names=DUAL_TWIST, fiber={"name": "fiber_0p6", "length_m": 0.6})
    ds = SimpleNamespace(meta=meta, path="unit.h5")
    assert default_model(ds, "fiber_0p6", "pignn").name == "pignn_fiber_0p6_dual.pt"
    assert default_model(ds, "fiber_0p6", "no_physics").name == "no_physics_fiber_0p6_dual.pt"
    planar = SimpleNamespace(meta=DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,),
                                              control_layout=({"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                                              control_names=("vx_m_s", "vy_m_s", "wz_rad_s"), fiber={"name": "fiber_0p6"}),
                             path="p.h5")
    assert default_model(planar, "fiber_0p6", "pignn").name == "pignn_fiber_0p6.pt"

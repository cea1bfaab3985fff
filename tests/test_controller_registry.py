"""The controller registry: every registered controller builds and conforms to the `Controller` Protocol; one validation
with one error naming the choices; settings from configs/controllers/*.yaml; a user's factory by import path."""

import shutil
import textwrap

import numpy as np
import pytest

from coiler import controller_registry as reg
from coiler.core.errors import CoilerError, ConfigError, UnknownNameError
from coiler.core.interfaces import Controller
from coiler.core.types import ControlDecision, ControlTarget, Keypoints, Observation, SensorStatus, n_controls
from coiler.tasks import load_task
from coiler.trial import load_mpc_config


@pytest.fixture(scope="module")
def task():
    return load_task("case1")


def _ctx(task, **kw):
    return reg.ControllerContext(task, n_controls(task.config.dimension), load_mpc_config(realtime=False), **kw)


def _target(task) -> ControlTarget:
    return ControlTarget(task.config.target, task.config.weights, np.zeros(2), task.fiber.length_m,
                         np.array([-0.65, 0.0]), np.array([0.65, 0.65]), keepout_center_m=np.array([0.10, 0.85]))


def _observation(task, history_len: int) -> Observation:
    s = np.linspace(0.0, task.fiber.length_m, task.fiber.n_markers)
    arc = np.c_[np.sin(2.5 * s) / 2.5, (1 - np.cos(2.5 * s)) / 2.5]  # a resting arc of curvature 2.5 1/m
    kp = Keypoints(arc, np.ones(len(arc)), SensorStatus.OK, 0.0)
    return Observation(kp, np.repeat(arc[None], history_len, axis=0), np.r_[arc[-1], 0.02], 2.5 * task.fiber.length_m,
                       np.zeros(3), 0.0)


def _structured_model_file(folder):
    """An (untrained) structured model for the shipped planar models' layout: no planar structured file is shipped yet."""
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import DatasetMeta
    from coiler.predictor.export import MODELS_DIR, export_torchscript, make_metadata, read_metadata
    from coiler.predictor.train import build_model

    md = read_metadata(MODELS_DIR / "pignn_fiber_0p6.pt")
    meta = DatasetMeta(N=md["N"], d=md["d"], n_u=md["n_u"], dt_s=md["dt_s"], fixed_nodes=tuple(md["fixed_nodes"]),
                       control_layout=tuple(md["control_layout"]), control_names=tuple(md["control_names"]), fiber=md["fiber"])
    cfg = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True}}})
    model = build_model(meta, cfg)
    return export_torchscript(model, make_metadata(model, meta, cfg.model_dump(), {}), folder / "structured_fiber_0p6.pt")


@pytest.mark.parametrize("name", list(reg.CONTROLLERS))
def test_every_registered_controller_conforms_to_the_protocol(task, name, tmp_path):
    shipped = name != "structured" or any(e.get("variant") == "structured" and e.get("cell") == "planar_one_arm" for e in _manifest_entries())
    built = reg.build(name, _ctx(task) if shipped else _ctx(task, model_path=_structured_model_file(tmp_path)))
    ctrl = built.controller
    assert isinstance(ctrl, Controller)
    assert isinstance(ctrl.history_len, int) and ctrl.history_len >= 2
    ctrl.reset(_target(task))
    decision = ctrl.step(_observation(task, ctrl.history_len))
    assert isinstance(decision, ControlDecision) and isinstance(decision.status, str)
    assert decision.twist.shape == (3,) and np.all(np.isfinite(decision.twist))
    if name in ("pignn", "no_physics", "structured", "gnn_online_residual", "fkm"):
        assert built.info["model"].endswith((".pt", ".npz"))


def _manifest_entries() -> list[dict]:
    import json

    from coiler.predictor.export import MODELS_DIR

    return json.loads((MODELS_DIR / "manifest.json").read_text())["models"]


def test_unknown_name_is_one_line_listing_every_choice():
    with pytest.raises(UnknownNameError) as info:
        reg.resolve("magic")
    msg = str(info.value)
    assert "unknown controller 'magic'" in msg and "\n" not in msg
    assert all(name in msg for name in reg.CONTROLLERS) and "package.module:" in msg


def test_online_learning_probe_comes_from_its_config(task, tmp_path):
    configs = tmp_path / "configs"
    shutil.copytree(reg.config_root(), configs)
    (configs / "controllers" / "online_learning.yaml").write_text("probe_twist: [0.03, 0.01, 0.1]\nprobe_ticks: 3\n")
    source = reg.build("online_learning", _ctx(task, configs=configs)).controller.source
    assert np.array_equal(source.probe_twist, [0.03, 0.01, 0.1]) and source.probe_ticks == 3
    # probing: +a for probe_ticks ticks, then -a, per component
    assert [float(source._probe_schedule(k)[0]) for k in range(6)] == [0.03] * 3 + [-0.03] * 3

    (configs / "controllers" / "online_learning.yaml").write_text("probe_twist: [0.03, 0.01]\n")
    with pytest.raises(ConfigError, match=r"online_learning.yaml: field 'probe_twist': expected 1 or 3 values"):
        reg.build("online_learning", _ctx(task, configs=configs))
    (configs / "controllers" / "gnn_online_residual.yaml").write_text("gain: 2.0\n")
    with pytest.raises(ConfigError, match=r"gnn_online_residual.yaml.*gain"):
        reg.build("gnn_online_residual", _ctx(task, configs=configs))


def test_a_user_factory_plugs_in_by_import_path(task, tmp_path, monkeypatch):
    (tmp_path / "my_ctrl.py").write_text(textwrap.dedent("""
        import numpy as np
        from coiler.core.types import ControlDecision

        class Hold:
            history_len = 2

            def __init__(self, ctx):
                self.n_u = ctx.n_u

            def reset(self, target):
                pass

            def step(self, obs):
                return ControlDecision(np.zeros(self.n_u), "ok")

        def not_a_controller(ctx):
            return object()

        NOT_CALLABLE = 3
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    built = reg.build("my_ctrl:Hold", _ctx(task))
    assert isinstance(built.controller, Controller) and built.info == {"factory": "my_ctrl:Hold"}
    for bad, fragment in [("my_ctrl:not_a_controller", "built a object, which is not a Controller"),
                          ("my_ctrl:NOT_CALLABLE", "has no callable 'NOT_CALLABLE'"),
                          ("my_ctrl:Missing", "has no callable 'Missing'"),
                          ("no_such_pkg.mod:Thing", "cannot import module 'no_such_pkg.mod'")]:
        with pytest.raises(CoilerError) as info:
            reg.build(bad, _ctx(task))
        assert fragment in str(info.value) and "\n" not in str(info.value)

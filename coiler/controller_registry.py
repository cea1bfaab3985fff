"""Controllers by name: one table (`CONTROLLERS`, name → factory), one validation (`resolve`), one error message.

Every method of the paper's tables is the same MPC (`controllers.shape_controller.MpcShapeController`) with a different
model source, in every cell (the control layout, `ControllerContext.layout`, says what it drives); each entry's factory
builds it from a `ControllerContext` (the task, n_u, the MPC config, settings files).

The two-arm cell (a task with ``n_u = 12``, `coiler.core.types.DUAL_N_U`): an entry's ``dual`` factory builds its
two-arm version (the two-arm settings files: configs/controllers/*_dual.yaml); a name without one is a one-line error.

A name of the form ``package.module:Attr`` is imported instead of looked up: ``Attr`` is a factory — any callable taking a
`ControllerContext` and returning a `coiler.core.interfaces.Controller` (or a `BuiltController`); a class whose
``__init__(self, ctx)`` takes the context qualifies. So a user's own controller plugs in without editing this table.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError, DataError, UnknownNameError
from coiler.core.interfaces import Controller
from coiler.core.types import DUAL_N_U, DUAL_TWIST, twist_layout
from coiler.predictor import load_predictor
from coiler.predictor.fkm import load_fkm
from coiler.predictor.manifest import cell_name, metadata_variant, select
from coiler.tasks import Task
from controllers.config import MPCConfig, OnlineLearningConfig, ResidualConfig
from controllers.jacobian_sources import ConstantJacobianSource, OnlineJacobianSource, PosedPredictorSource, PredictorSource, ResidualSource
from controllers.layout import ControlLayout
from controllers.shape_controller import MpcShapeController


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory is given.

    task: the task (fiber, dimension, target); n_u: twist components the controller commands (`coiler.core.types.n_controls`);
    mpc: the MPC config (configs/controllers/mpc.yaml, already adjusted for lockstep/realtime); model_path: a model file
    chosen by the user (None: the one of ``models_dir`` that fits the task, see `coiler.predictor.manifest.select`);
    configs: the config folder; models_dir: a models folder with its own manifest.json (None: the shipped coiler/models).
    A two-arm task (``n_u = 12``) may pass the planar config (then configs/controllers/mpc_dual.yaml is used, with its
    OSQP time limit) or a config made for its layout (`MPCConfig.fits`).
    """

    task: Task
    n_u: int
    mpc: MPCConfig
    model_path: Path | None = None
    configs: Path = field(default_factory=config_root)
    models_dir: Path | None = None

    @property
    def n_out(self) -> int:
        """Stacked keypoint coordinates N·d."""
        return self.task.fiber.n_markers * self.task.config.dimension

    def settings(self, model: type, name: str):
        """The validated settings file ``configs/controllers/<name>.yaml`` as ``model``."""
        return load(model, self.configs / "controllers" / f"{name}.yaml")

    @property
    def dual(self) -> bool:
        """True for the two-arm cell (12 controls: both arms' spatial twists)."""
        return self.n_u == DUAL_N_U

    def per_input(self, values: list[float], name: str, field_name: str) -> np.ndarray:
        """A per-twist-component list from ``configs/controllers/<name>.yaml`` as (n_u,): one value for all, or n_u
        (two-arm cell: also 6, one per spatial twist component, used for both arms)."""
        if len(values) == 1:
            return np.full(self.n_u, float(values[0]))
        if self.dual and len(values) == DUAL_N_U // 2:
            return np.tile(np.asarray(values, float), 2)
        if len(values) != self.n_u:
            comps = ", ".join(DUAL_TWIST if self.dual else twist_layout(self.task.config.dimension))
            also = f", {DUAL_N_U // 2} (used for both arms)" if self.dual else ""
            raise ConfigError(f"{self.configs / 'controllers' / (name + '.yaml')}: field '{field_name}': expected 1{also} or "
                              f"{self.n_u} values (one per twist component {comps}), got {len(values)}")
        return np.asarray(values, float)

    @property
    def layout(self) -> ControlLayout:
        """The control layout: arms of the task's dimension's twist (`twist_layout`), as many as n_u holds."""
        components = twist_layout(self.task.config.dimension)
        return ControlLayout.uniform(components, max(1, self.n_u // len(components)))

    def dual_mpc(self) -> MPCConfig:
        """The two-arm MPC config: ``mpc`` if it is one, else configs/controllers/mpc_dual.yaml with ``mpc``'s OSQP time
        limit (the loop's lockstep / realtime choice) — its step must equal ``mpc``'s (the loop period)."""
        if self.mpc.fits(self.layout):
            return self.mpc
        path = self.configs / "controllers" / "mpc_dual.yaml"
        cfg = load(MPCConfig, path)
        if cfg.dt_s != self.mpc.dt_s:
            raise ConfigError(f"{path}: field 'dt_s': {cfg.dt_s} s, expected the loop period {self.mpc.dt_s} s (mpc.yaml)")
        return cfg.model_copy(update={"osqp": cfg.osqp.model_copy(update={"time_limit_s": self.mpc.osqp.time_limit_s})})


@dataclass(frozen=True)
class BuiltController:
    """A controller and what its run's summary records about it (e.g. the model file)."""

    controller: Controller
    info: dict = field(default_factory=dict)


Factory = Callable[[ControllerContext], "BuiltController | Controller"]


DUAL_CELL = "dual_two_arm"  # `coiler.predictor.manifest.cell_name` of the two-arm layout (d = 3, n_u = 12, both ends)


def task_cell(task: Task) -> str:
    """The model manifest's name of the cell a task runs in (its cell file's ``model_cell``: `DUAL_CELL` for the
    two-arm cell, ``planar_one_arm`` for the planar one)."""
    return task.cell_config.model_cell


def _models_folder(models_dir: Path | None) -> Path:
    from coiler.predictor.export import MODELS_DIR

    return Path(models_dir) if models_dir is not None else MODELS_DIR


def _select(task: Task, variant: str, kinds: tuple[str, ...], models_dir: Path | None) -> Path:
    """The file of the models folder that fits ``task`` (cell, fiber length) and has ``variant`` (one-line error if none)."""
    return select(_models_folder(models_dir), task_cell(task), task.fiber.length_m, variant, kinds,
                  wanted_for=f"task '{task.name}' (fiber '{task.fiber.name}')")


def _shipped_model(kind: str) -> Callable[[Task, Path | None], Path]:
    """The TorchScript predictor of variant ``kind`` that fits the task, from the models folder's manifest."""
    def path(task: Task, models_dir: Path | None = None) -> Path:
        return _select(task, kind, ("torchscript",), models_dir)

    return path


def _shipped_fkm(task: Task, models_dir: Path | None = None) -> Path:
    """The fit-fkm Jacobian that fits the task, from the models folder's manifest."""
    return _select(task, "fkm", ("fkm",), models_dir)


@dataclass(frozen=True)
class ControllerEntry:
    """description: one line for --help and tables; build: the factory; model_file: the model it loads for a task from a
    models folder (``(task, models_dir)``; None: a model-free controller); dual: the factory of its two-arm version
    (None: planar only); in_tables: part of ``--controllers all`` (the paper's methods and our baselines; an experimental
    controller without a shipped model is named explicitly)."""

    description: str
    build: Factory
    model_file: Callable[[Task, Path | None], Path] | None = None
    dual: Factory | None = None
    in_tables: bool = True


def check_model_fiber(path: Path, model_fiber: dict, task: Task, rel_tol: float = 0.05) -> None:
    """A model trained on a fiber of another length than the task's is a one-line `DataError`.

    Length is what the model's keypoint spacing depends on; stiffness and friction may differ (the 'untrained fiber').
    """
    length = model_fiber.get("length_m")
    if length is None:
        raise DataError(f"{path}: model metadata has no fiber length; cannot check it fits fiber '{task.fiber.name}'")
    if abs(float(length) - task.fiber.length_m) > rel_tol * task.fiber.length_m:
        raise DataError(f"{path}: model was trained on a {float(length):.2f} m fiber ('{model_fiber.get('name', '?')}'), "
                        f"task '{task.name}' uses '{task.fiber.name}' ({task.fiber.length_m:.2f} m)")


def check_model_cell(path: Path, metadata: dict, task: Task) -> None:
    """A model made for another cell (dimension, control inputs or layout) than the task's is a one-line `DataError`."""
    got = cell_name(metadata.get("d"), metadata.get("n_u"), metadata.get("control_layout"), metadata.get("N"))
    want = task_cell(task)
    if got != want:
        raise DataError(f"{path}: model is for cell {got or 'unknown (no d/n_u in its metadata)'}, task '{task.name}' "
                        f"runs in cell {want}")


def check_model_variant(path: Path, metadata: dict, variant: str, controller: str) -> None:
    """Weights of the wrong variant (pignn weights under a no_physics controller, or the reverse) are a one-line
    `DataError`: the model's metadata ``variant`` (structured models) or else ``physics_loss`` (whether it was trained
    with the physics term) says what it is (`coiler.predictor.manifest.metadata_variant`)."""
    got = metadata_variant(metadata)
    if got is None:
        raise DataError(f"{path}: model metadata has no 'physics_loss': cannot tell whether it is a pignn or a no_physics "
                        f"model (controller '{controller}' needs {variant})")
    if got != variant:
        why = "variant: structured" if got == "structured" else f"physics_loss: {str(bool(metadata['physics_loss'])).lower()}"
        raise DataError(f"{path}: a {got} model ({why}) cannot run as controller '{controller}', which needs a {variant} model")


def _mpc_controller(ctx: ControllerContext, source) -> Controller:
    return MpcShapeController(source, ctx.mpc, ctx.task.fiber.n_markers, ctx.task.config.dimension, ctx.n_u, ctx.layout)


def _learned(ctx: ControllerContext, kind: str, controller: str):
    """The TorchScript predictor of variant ``kind`` for the task (given, or the one of the models folder that fits),
    checked (shapes, rate = the MPC's step, which is the loop period in both cells, cell, fiber length, variant) and
    warmed up."""
    path = ctx.model_path or _shipped_model(kind)(ctx.task, ctx.models_dir)
    predictor = load_predictor(path, expect_N=ctx.task.fiber.n_markers, expect_d=ctx.task.config.dimension,
                               expect_dt_s=ctx.mpc.dt_s, expect_n_u=ctx.n_u)
    check_model_cell(path, predictor.metadata, ctx.task)
    check_model_fiber(path, predictor.metadata.get("fiber", {}), ctx.task)
    check_model_variant(path, predictor.metadata, kind, controller)
    predictor.warm_up()  # TorchScript optimises on its first calls: do them at set-up, not in the first ticks
    return predictor, {"model": str(path)}


def _predictor_mpc(kind: str) -> Factory:
    def build(ctx: ControllerContext) -> BuiltController:
        predictor, info = _learned(ctx, kind, kind)
        return BuiltController(_mpc_controller(ctx, PredictorSource(predictor)), info)

    return build


def _residual_source(ctx: ControllerContext, settings: str):
    """(the no-physics predictor + bounded Broyden correction with ``configs/controllers/<settings>.yaml``, info)."""
    cfg = ctx.settings(ResidualConfig, settings)
    scale = ctx.per_input(cfg.twist_scale, settings, "twist_scale")
    predictor, info = _learned(ctx, "no_physics", "gnn_online_residual")
    source = ResidualSource(predictor, ctx.n_out, ctx.n_u, ctx.mpc.dt_s, scale, gain=cfg.gain,
                            min_scaled_twist=cfg.min_scaled_twist, max_ratio=cfg.max_ratio)
    return source, info


def _residual(ctx: ControllerContext) -> BuiltController:
    source, info = _residual_source(ctx, "gnn_online_residual")
    return BuiltController(_mpc_controller(ctx, source), info)


def _online_source(ctx: ControllerContext, name: str):
    """The probe-then-Broyden model source with the settings of ``configs/controllers/<name>.yaml``."""
    cfg = ctx.settings(OnlineLearningConfig, name)
    probe = ctx.per_input(cfg.probe_twist, name, "probe_twist")
    if cfg.probe_order is not None and len(cfg.probe_order) != ctx.n_u:
        raise ConfigError(f"{ctx.configs / 'controllers' / (name + '.yaml')}: field 'probe_order': expected a permutation of "
                          f"0..{ctx.n_u - 1}, got {cfg.probe_order}")
    return OnlineJacobianSource(ctx.n_out, ctx.n_u, ctx.mpc.dt_s, probe_twist=probe, probe_ticks=cfg.probe_ticks, gain=cfg.gain,
                                probe_order=cfg.probe_order)


def _online_learning(ctx: ControllerContext) -> BuiltController:
    return BuiltController(_mpc_controller(ctx, _online_source(ctx, "online_learning")))


def _fkm_source(ctx: ControllerContext):
    """(the fit-fkm constant Jacobian that fits the task, checked, as a model source; info)."""
    path = ctx.model_path or _shipped_fkm(ctx.task, ctx.models_dir)
    J, meta = load_fkm(path, ctx.n_out, ctx.n_u)  # J's shape (N·d, n_u) is checked there
    meta = meta if isinstance(meta, dict) else {}
    if "d" in meta:  # fit-fkm records d, n_u and the fiber; a hand-made J of the right shape is the user's choice
        check_model_cell(path, meta, ctx.task)
    if isinstance(meta.get("fiber"), dict) and "length_m" in meta["fiber"]:
        check_model_fiber(path, meta["fiber"], ctx.task)
    return ConstantJacobianSource(J), {"model": str(path)}


def _fkm(ctx: ControllerContext) -> BuiltController:
    source, info = _fkm_source(ctx)
    return BuiltController(_mpc_controller(ctx, source), info)


def _pure_physical(ctx: ControllerContext) -> BuiltController:
    from controllers.planar_physical import GripperYawSource, PlanarPhysicalConfig

    predictor = ctx.settings(PlanarPhysicalConfig, "pure_physical").build(ctx.task.fiber, ctx.mpc.dt_s)
    return BuiltController(_mpc_controller(ctx, GripperYawSource(predictor)))


def _rod_physical(ctx: ControllerContext) -> BuiltController:
    from controllers.planar_physical import GripperYawSource, PlanarPhysicalConfig

    predictor = ctx.settings(PlanarPhysicalConfig, "rod_physical").build(ctx.task.fiber, ctx.mpc.dt_s)
    return BuiltController(_mpc_controller(ctx, GripperYawSource(predictor)))


def _dual_controller(ctx: ControllerContext, source) -> Controller:
    return MpcShapeController(source, ctx.dual_mpc(), ctx.task.fiber.n_markers, ctx.task.config.dimension, ctx.n_u, ctx.layout)


def _predictor_dual(kind: str) -> Factory:
    """The two-arm version of a learned-predictor controller: the 3D predictor of variant ``kind`` + the dual MPC."""
    def build(ctx: ControllerContext) -> BuiltController:
        predictor, info = _learned(ctx, kind, kind)
        return BuiltController(_dual_controller(ctx, PredictorSource(predictor)), info)

    return build


def _residual_dual(ctx: ControllerContext) -> BuiltController:
    """GNN + Online Residual in the two-arm cell (configs/controllers/gnn_online_residual_dual.yaml) + the dual MPC."""
    source, info = _residual_source(ctx, "gnn_online_residual_dual")
    return BuiltController(_dual_controller(ctx, source), info)


def _fkm_dual(ctx: ControllerContext) -> BuiltController:
    """FKM + MPC in the two-arm cell: the constant (N·3, 12) Jacobian fitted on the 3D data (`coiler fit-fkm`)."""
    source, info = _fkm_source(ctx)
    return BuiltController(_dual_controller(ctx, source), info)


def _online_learning_dual(ctx: ControllerContext) -> BuiltController:
    return BuiltController(_dual_controller(ctx, _online_source(ctx, "online_learning_dual")))


def _pure_physical_dual(ctx: ControllerContext) -> BuiltController:
    try:
        from controllers.rod3d import Rod3DPredictor
    except ImportError:
        raise ConfigError("controller 'pure_physical' for the two-arm cell needs the 3D rod predictor controllers/rod3d.py, "
                          "which this installation lacks") from None
    predictor = Rod3DPredictor(ctx.task.fiber, dt_s=ctx.mpc.dt_s)
    return BuiltController(_dual_controller(ctx, PosedPredictorSource(predictor)))


CONTROLLERS: dict[str, ControllerEntry] = {
    "pignn": ControllerEntry("Ours: PIGNN predictor + MPC", _predictor_mpc("pignn"), _shipped_model("pignn"),
                             dual=_predictor_dual("pignn")),
    "no_physics": ControllerEntry("Ours (w/o physical): the same network trained without the physics loss + MPC",
                                  _predictor_mpc("no_physics"), _shipped_model("no_physics"), dual=_predictor_dual("no_physics")),
    "structured": ControllerEntry("Physics-structured predictor (rod step with identified parameters + learned residual) + MPC",
                                  _predictor_mpc("structured"), _shipped_model("structured"), dual=_predictor_dual("structured"),
                                  in_tables=False),
    "gnn_online_residual": ControllerEntry("GNN + Online Residual: the no-physics GNN + an online Broyden Jacobian correction + MPC",
                                           _residual, _shipped_model("no_physics"), dual=_residual_dual),
    "online_learning": ControllerEntry("Online learning: probed + Broyden-updated quasi-static Jacobian + MPC", _online_learning,
                                       dual=_online_learning_dual),
    "fkm": ControllerEntry("FKM + MPC: a quasi-static Jacobian fitted offline to the training data, not updated online", _fkm, _shipped_fkm,
                           dual=_fkm_dual),
    "pure_physical": ControllerEntry("Pure physical: the 3D discrete elastic rod at nominal material, simulated from "
                                     "the keypoints (finite-difference Jacobian) + MPC", _pure_physical, dual=_pure_physical_dual),
    "rod_physical": ControllerEntry("Fast planar rod: pure_physical's rod simulated one tick from rest (finite-difference "
                                    "Jacobian) + MPC", _rod_physical),
}


def names_help() -> str:
    """The registered names, for --help texts."""
    return ", ".join(CONTROLLERS) + ", or package.module:Factory"


def _import_from_cwd(module_name: str):
    """Import ``module_name`` as ``python -m`` would: the current directory first, then the usual path."""
    cwd = os.getcwd()
    added = cwd not in sys.path
    if added:
        sys.path.insert(0, cwd)
    try:
        return importlib.import_module(module_name)
    finally:
        if added:
            sys.path.remove(cwd)


def table_names(dual: bool) -> list[str]:
    """What ``--controllers all`` means: the table controllers, only those with a two-arm version when a task is dual."""
    return [n for n, e in CONTROLLERS.items() if e.in_tables and (e.dual is not None or not dual)]


def check_cells(names: list[str], tasks: list[Task]) -> None:
    """A registered planar-only controller asked for a two-arm task is a one-line `ConfigError` before any trial."""
    dual = [t.name for t in tasks if getattr(t, "cell", "planar") == "dual"]
    for n in names:
        if dual and n in CONTROLLERS and CONTROLLERS[n].dual is None:
            raise ConfigError(f"--controllers: '{n}' is planar only and task '{dual[0]}' is a two-arm task; the two-arm "
                              f"controllers are: {', '.join(dual_names())}")


def dual_names() -> list[str]:
    """The registered controllers that have a two-arm version."""
    return [n for n, e in CONTROLLERS.items() if e.dual is not None]


def resolve(name: str, ctx: ControllerContext | None = None) -> Factory:
    """The factory for a registered name or a ``package.module:Attr`` import path; else a one-line `UnknownNameError`.

    With ``ctx`` of a two-arm task (``ctx.dual``) a registered name gives its two-arm factory, or a one-line
    `ConfigError` if it is planar only. A plug-in factory is given the context as it is.
    """
    entry = CONTROLLERS.get(name)
    if entry is not None:
        if ctx is not None and ctx.dual:
            if entry.dual is None:
                raise ConfigError(f"controller '{name}' is planar only: task '{ctx.task.name}' runs in the two-arm cell "
                                  f"(n_u = {DUAL_N_U}), for which the controllers are: {', '.join(dual_names())}")
            return entry.dual
        return entry.build
    if ":" not in name:
        raise UnknownNameError(f"unknown controller '{name}': expected one of {names_help()}")
    module_name, _, attr = name.partition(":")
    try:
        module = _import_from_cwd(module_name)
    except ImportError as err:
        raise UnknownNameError(f"controller '{name}': cannot import module '{module_name}' ({err})") from None
    factory = getattr(module, attr, None) if attr else None
    if not callable(factory):
        raise UnknownNameError(f"controller '{name}': module '{module_name}' has no callable '{attr}'")
    return factory


def model_file(name: str, task: Task, model_path: Path | None = None, models_dir: Path | None = None) -> Path | None:
    """The model file the named controller loads for ``task`` (``model_path`` if the user gave one, else the one of
    ``models_dir`` — default the shipped folder — that fits the task; None if model-free or a plug-in, whose files
    coiler does not know). Nothing fits: a one-line `DataError`."""
    resolve(name)
    entry = CONTROLLERS.get(name)
    if entry is None or entry.model_file is None:
        return None
    return Path(model_path) if model_path is not None else entry.model_file(task, models_dir)


def build(name: str, ctx: ControllerContext) -> BuiltController:
    """Build the named controller; what the factory returns must satisfy the `Controller` Protocol (one-line error if not)."""
    made = resolve(name, ctx)(ctx)
    built = made if isinstance(made, BuiltController) else BuiltController(made, {"factory": name} if name not in CONTROLLERS else {})
    if not isinstance(built.controller, Controller):
        raise ConfigError(f"controller '{name}': built a {type(built.controller).__name__}, which is not a Controller "
                          "(needs history_len, reset(target), step(observation))")
    return built

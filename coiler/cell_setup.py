"""What both cells' trial set-ups share: the trial's options, the controller (by registry name), the loop's clock and
parts, the seed's drawn values, and `CellSetup` — what a set-up hands the shared run (`coiler.trial`).

Its own module so that `coiler.trial` (the run, the planar set-up) and `coiler.dual_trial` (the two-arm set-up) both
import it and neither imports the other's caller: the arrows run trial → dual_trial → cell_setup.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coiler import controller_registry
from coiler.cells import CellConfig
from coiler.clock import LockstepClock, WallClock
from coiler.controller_registry import ControllerContext
from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.core.interfaces import Controller
from coiler.loop import CoilingLoop, LoopConfig, LoopResult, TickRecord
from coiler.online_adapt import check_request
from coiler.safety import SafetyRule, cell_rules
from coiler.stopping import HOLD, StopProtocol
from coiler.tasks import Task
from controllers.config import MPCConfig
from controllers.winding import WindingConfig, WindingController


@dataclass
class TrialOptions:
    controller: str = "pignn"
    seed: int = 0
    realtime: bool = False
    video: bool = False
    runs_root: Path = Path("runs")
    duration_s: float | None = None
    model_path: Path | None = None
    models_dir: Path | None = None  # --models DIR: a models folder with its own manifest.json (None: the shipped models)
    calibration_path: Path | None = None
    command: str = ""
    progress: Callable[[TickRecord], None] | None = None
    rerun: bool = False  # --rerun: record run.rrd (coiler.rerun_log, extra coiler[viz])
    adapt: str | None = None  # --adapt online: update the learned predictor during the trial (coiler.online_adapt)
    # The run folder to create and write (a batch names it up front, so that a trial that crashes or whose worker dies
    # still has a known folder for its traceback); None: a new time-stamped folder under runs_root.
    run_dir: Path | None = None
    stop: StopProtocol = HOLD  # when the trial ends before its time limit (coiler.stopping; a suite's `stop:`)

    def __post_init__(self) -> None:
        """Refuse a bad seed, duration or --adapt request before anything is built (one-line `ConfigError`)."""
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or not 0 <= self.seed < 2**32:
            raise ConfigError(f"trial seed: expected an integer in [0, 2^32), got {self.seed!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"trial duration_s: expected a finite number > 0 (s), got {self.duration_s!r}")
        if self.adapt is not None:
            check_request(self.adapt, self.controller)
    # Test/bench hook: (rig, sensor, controller, seed) -> the (rig, sensor, controller) the loop uses, e.g. fault-injecting
    # or monitoring wrappers (coiler.faults); production code never sets it.
    wrap: Callable[..., tuple] | None = None


def load_mpc_config(realtime: bool = True) -> MPCConfig:
    """configs/controllers/mpc.yaml; realtime=False (headless lockstep trials): no wall-time cap on a QP solve — the cap
    would make a trial's result depend on the machine's load, and a seed must fix a trial; the loop still times every
    tick and counts overruns."""
    mpc_cfg = load(MPCConfig, config_root() / "controllers" / "mpc.yaml")
    if not realtime:
        mpc_cfg = mpc_cfg.model_copy(update={"osqp": mpc_cfg.osqp.model_copy(update={"time_limit_s": 0.0})})
    return mpc_cfg


def build_controller(name: str, task: Task, model_path: Path | None, n_u: int, realtime: bool = True,
                     mpc_config: MPCConfig | None = None, models_dir: Path | None = None) -> tuple[Controller, dict]:
    """The named controller (a `coiler.controller_registry` name or ``package.module:Factory``) for the task
    (models: ``model_path`` if given, else the one of ``models_dir`` — default the shipped folder — that fits the task's
    cell and fiber length); returns it and what the summary records about it."""
    mpc_cfg = mpc_config if mpc_config is not None else load_mpc_config(realtime)
    built = controller_registry.build(name, ControllerContext(task, n_u, mpc_cfg, model_path, models_dir=models_dir))
    if task.config.reel is None:
        return built.controller, built.info
    winding = load(WindingConfig, config_root() / "controllers" / "winding.yaml")  # a reel task: wound in stages
    controller = WindingController(built.controller, task.config.reel, 0.5 * task.fiber.diameter_m,
                                   np.linspace(0.0, task.fiber.length_m, task.fiber.n_markers), winding)
    return controller, {**built.info, "winding": winding.model_dump()}


@dataclass
class CellSetup:
    """What a cell's set-up hands the shared trial run: the rig (closed at the end), the loop, the overhead camera's
    projection for the video ((N, 3) table points → (N, 2) pixels; the video shows the first view a tick perceived),
    the plots, and what the summary records about the start (``drawn``: the seed's draws; ``extra``: more summary keys)."""

    rig: object
    loop: CoilingLoop
    project: Callable[[np.ndarray], np.ndarray]
    plots: Callable[[Path, list], None]
    drawn: dict
    extra: dict
    rerun: Callable[[Path, str], object] | None = None
    final: Callable[[], dict] | None = None  # more summary keys known only after the run (e.g. --adapt online's totals)
    per_tick: Callable[[TickRecord], None] | None = None  # evaluation after each tick (e.g. the reel's winding from truth)
    judge: Callable[[LoopResult], dict] | None = None  # summary keys that replace the shape rule's (e.g. a reel task's verdict)


@dataclass
class CellParts:
    """What a cell's physical set-up builds for a trial (`coiler.trial.CELL_SETUPS`): the rig (reset with the seed, its
    start driven in), the calibrated sensor, the motion generator (one command per arm), the arms' kinematics
    (`coiler.loop.GripperKinematics`), the controller's target, the servo rate, the overhead camera's projection, the
    seed's draws and more summary keys, a fixed end to mark in the plots, and the --rerun logger's factory (if the cell
    records one)."""

    rig: object
    sensor: object
    motion: object
    grippers: Callable
    target: object
    servo_hz: float
    project: Callable[[np.ndarray], np.ndarray]
    drawn: dict
    extra: dict
    clip_m: np.ndarray | None = None
    rerun: Callable[[Path, str], object] | None = None


def loop_parts(opts: TrialOptions, loop_cfg: LoopConfig, rig, sensor, controller):
    """The loop's clock (wall clock with --realtime, discounting the simulated rig's render and physics time; else
    lockstep) and the (rig, sensor, controller) it runs on (the ``wrap`` hook's, when set)."""
    period = 1.0 / loop_cfg.tick_hz
    clock = WallClock(period, simulated_plant=True) if opts.realtime else LockstepClock(period)
    parts = (rig, sensor, controller) if opts.wrap is None else opts.wrap(rig, sensor, controller, opts.seed)
    return clock, parts


def drawn_values(task: Task, params, curvature: float | None) -> dict:
    """Every value the seed drew for the trial, beside the nominal it was drawn around: friction (and its scale of the
    fiber's μ), stiffness and damping scales, each inner marker's arc-length offset from equal spacing, the initial
    curvature (and its offset from the task's). ``randomized``: whether the fiber's values were drawn at all."""
    cfg = task.config
    out: dict = {"randomized": bool(cfg.randomize_fiber)}
    if curvature is not None:  # the planar cell's initial arc (None: the two-arm cell, whose draws its set-up adds)
        out.update({"initial_curvature_1_m": float(curvature),
                    "initial_curvature_offset_1_m": float(curvature - cfg.initial.curvature_1_m)})
    if params is None:
        return out
    nominal = np.linspace(0.0, task.fiber.length_m, task.fiber.n_markers)
    out.update({"friction": float(params.friction), "friction_nominal": float(task.fiber.friction),
                "friction_scale": float(params.friction_scale), "stiffness_scale": float(params.stiffness_scale),
                "damping_scale": float(params.damping_scale),
                "marker_offsets_m": (np.asarray(params.marker_arclengths_m, float) - nominal).tolist()})
    return out


def loop_rules(cell: CellConfig, loop_cfg: LoopConfig, target, realtime: bool) -> list[SafetyRule]:
    """The cell's safety rules (its file's ``safety.rules``; the markers its arms hold) for ``target`` (a
    `ControlTarget` with a clip, or a two-arm target without one)."""
    return cell_rules(cell.safety.rules, [a.holds_marker for a in cell.arms], loop_cfg, target.target_m.shape[0],
                      target.fiber_length_m, getattr(target, "clip_m", None), realtime)

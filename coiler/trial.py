"""One headless coiling trial: build rig, sensor, controller and motion for a task; run the loop; write the run folder.

Everything here is wiring; behaviour lives in the components. The controller is chosen by name from
`coiler.controller_registry` (the PIGNN-MPC "pignn" and the paper's baselines, all the same MPC with a different model
source) or given as ``package.module:Factory``. The trial's seed fixes
the rig (fiber parameters drawn from the fiber's ranges when the task randomises them; initial curvature jitter).
One set-up serves every cell (`cell_setup`): the task's cell file says its physical part (`CELL_SETUPS`: the table
cell here, the hanging two-arm start with its seeded grip-point / tool jitter in `coiler.dual_trial`); the controller,
the loop and the run (`_execute`: run folder, video, summary) are shared.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from coiler import crash_inject
from coiler.cell_setup import CellParts, CellSetup, TrialOptions, build_controller, drawn_values, load_mpc_config, loop_parts, loop_rules
from coiler.cells import CellConfig
from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.core.geometry import yaw_of
from coiler.core.schemas import RobotConfig
from coiler.core.types import ControlTarget
from coiler.core.ur5 import UR5Kinematics
from coiler.dual_trial import hanging_checks, hanging_parts
from coiler.hot_path import one_compute_thread
from coiler.interrupts import interrupt_exit_code
from coiler.loop import CoilingLoop, LoopConfig, LoopResult, TickRecord, one_arm_grippers
from coiler.metrics import judge, tail_mean
from coiler.online_adapt import attach_online, trial_label
from coiler.plots import write_plots
from coiler.reel_metrics import ReelMonitor
from coiler.rerun_log import RRD_NAME, RerunTickLogger, import_rerun
from coiler.result_store import sha256_file
from coiler.rig_calibration import ensure_calibration
from coiler.run_folder import TickLog, VideoWriter, make_run_dir, write_summary
from coiler.safety import MODEL_FAULT_PREFIXES
from coiler.servo import OneArmMotion
from coiler.settings_check import check_rates, check_stretch
from coiler.stopping import StopRule
from coiler.tasks import Task
from controllers.config import MotionConfig, MPCConfig
from controllers.motion import TwistMotion

__all__ = ["CellSetup", "TrialOptions", "build_controller", "drawn_values", "fault_counts", "load_mpc_config", "run_trial"]



def _percentiles(values: list[float]) -> dict:
    a = np.asarray(values, float)
    if a.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def run_trial(task: Task, opts: TrialOptions) -> dict:
    """Run one trial and write its run folder; returns the summary (also in summary.json).

    The folder is always true: ticks.jsonl grows a line per tick; summary.json is written atomically at the end, and also
    when the run ends by an exception or interrupt (reason "interrupted" or "error: ..."), before the exception goes on.
    The task's cell file says the set-up (`cell_setup`).
    ``$COILER_INJECT_CRASH`` (`coiler.crash_inject`, a test hook) may make the trial raise or die at a seeded tick.
    """
    import torch

    crash_inject.from_env()  # a bad injection spec is a one-line error before anything is built

    # One intra-op thread: a second one gave 30-600 ms spikes per prediction on 2 busy cores (measured here: 670 ms
    # median with 2 threads vs 1.2 ms with 1 for the PIGNN forward + Jacobian).
    torch.set_num_threads(1)
    threads = one_compute_thread() if opts.realtime else None  # --realtime: no pool thread competes with the loop
    if opts.rerun and not task.cell_config.rerun:
        raise ConfigError(f"--rerun: recording run.rrd is not available on the {task.cell} cell yet (planar tasks only)")
    if opts.rerun:  # --rerun: fail before the trial when rerun-sdk is missing
        import_rerun()
    loop_cfg = load(LoopConfig, config_root() / "loop.yaml")
    mpc_cfg = load_mpc_config(opts.realtime)
    setup, ctrl_info = cell_setup(task, opts, loop_cfg, mpc_cfg)
    if threads is not None:
        setup.extra["compute_threads_pinned"] = threads
    try:
        return _execute(task, opts, setup, loop_cfg, ctrl_info)
    finally:
        setup.rig.close()


def cell_setup(task: Task, opts: TrialOptions, loop_cfg: LoopConfig, mpc_cfg: MPCConfig) -> tuple[CellSetup, dict]:
    """The task's cell set up for a trial, from its cell file: the settings checks and the physical parts (rig, seeded
    start, sensor, motion, target) of its ``setup`` (`CELL_SETUPS`), then what every cell shares — the controller, the
    loop with the cell's n_u and rules, the plots. Returns (set-up, controller info); the caller closes ``setup.rig``."""
    cfg, cell = task.config, task.cell_config
    checks, build_parts = CELL_SETUPS[cell.setup]
    checks(task, opts, loop_cfg, mpc_cfg, cell)
    controller, ctrl_info = build_controller(opts.controller, task, opts.model_path, cell.n_u, mpc_config=mpc_cfg,
                                             models_dir=opts.models_dir)
    adapter = None
    if opts.adapt is not None:  # --adapt online: the predictor source becomes the adapting one
        adapter = attach_online(controller, opts.controller, task, opts.seed)
    parts = build_parts(task, opts, loop_cfg, cell)  # after the model checks: importing pybullet prints a banner
    try:
        clock, (loop_rig, loop_sensor, loop_controller) = loop_parts(opts, loop_cfg, parts.rig, parts.sensor, controller)
        loop = CoilingLoop(loop_rig, loop_sensor, loop_controller, parts.motion, parts.grippers, parts.target,
                           history_len=controller.history_len, servo_hz=parts.servo_hz, config=loop_cfg, truth=parts.rig,
                           clock=clock, rules=loop_rules(cell, loop_cfg, parts.target, opts.realtime), n_u=cell.n_u)
    except BaseException:
        parts.rig.close()
        raise

    def plots(run_dir: Path, ticks: list) -> None:
        write_plots(run_dir, ticks, cfg.target, cfg.tolerance_m, cell, parts.clip_m, cfg.reel)

    setup = CellSetup(parts.rig, loop, parts.project, plots, parts.drawn, parts.extra, parts.rerun,
                      final=None if adapter is None else (lambda: {"adapt": adapter.summary()}))
    if cfg.reel is not None:
        setup.per_tick, setup.judge = reel_judging(task, parts.rig)
    return setup, ctrl_info


def _table_checks(task: Task, opts: TrialOptions, loop_cfg: LoopConfig, mpc_cfg: MPCConfig, cell: CellConfig) -> None:
    """The one-arm table cell's settings: the loop's rates and its stretch stop against the MPC's bound."""
    check_rates(loop_cfg, mpc_cfg, load(RobotConfig, cell.path("robots")).servo_hz, config_root())
    check_stretch(loop_cfg, mpc_cfg, task.fiber.length_m, task.config.dimension, config_root())


def _table_parts(task: Task, opts: TrialOptions, loop_cfg: LoopConfig, cell: CellConfig) -> CellParts:
    """The one-arm table cell: the rig with the seed's initial curvature, the calibrated marker sensor, the arm's motion
    and kinematics, the target with the clip."""
    from perception.sensor import MarkerSensor
    from sim_rig.reel import with_reel
    from sim_rig.rig import SimRig, load_rig_config

    cfg = task.config
    rng = np.random.default_rng(opts.seed)
    curvature = cfg.initial.curvature_1_m + rng.uniform(-1.0, 1.0) * cfg.initial.curvature_jitter_1_m  # drawn: in the summary
    base_rig = load_rig_config(cell.path("rig"))
    rig_cfg = with_reel(base_rig.model_copy(update={
        "randomize": cfg.randomize_fiber,
        "initial_layout": base_rig.initial_layout.model_copy(update={"curvature_1_m": float(curvature)}),
    }), cfg.reel)
    rig = SimRig.from_names(fiber=task.fiber, rig_config=rig_cfg, camera_config=cell.path("cameras"), robot_config=cell.path("robots"))
    try:
        calib_path = opts.calibration_path or ensure_calibration(rig)
        rig.reset(opts.seed)
        clip = np.asarray(rig_cfg.clip_position_m, float)
        sensor = MarkerSensor.from_files(calib_path, task.fiber, clip, cell.path("perception"), camera=rig.camera_config,
                                         clip_heading_rad=rig_cfg.clip_yaw_rad)
        motion_cfg = load(MotionConfig, config_root() / "controllers" / "motion.yaml")
        motion = TwistMotion(rig.robot_config, motion_cfg)
        kin = UR5Kinematics(rig.robot_config)

        def gripper_pose(q: np.ndarray) -> tuple[np.ndarray, float]:
            T = kin.tcp_pose(q)
            return T[:3, 3].copy(), yaw_of(T)

        target = ControlTarget(cfg.target, cfg.weights, clip, task.fiber.length_m,
                               np.asarray(cfg.workspace_min_m, float), np.asarray(cfg.workspace_max_m, float),
                               keepout_center_m=np.asarray(rig.robot_config.base_position_m[:2], float))
    except BaseException:
        rig.close()
        raise

    def rerun(run_dir: Path, name: str):
        return RerunTickLogger(run_dir / RRD_NAME, cfg.target, sensor.camera.project, gripper_pose, recording_name=name)

    return CellParts(rig, sensor, OneArmMotion(motion), one_arm_grippers(gripper_pose), target, rig.robot_config.servo_hz,
                     sensor.camera.project, drawn_values(task, rig.params, curvature), {"initial_curvature_1_m": curvature},
                     clip_m=clip, rerun=rerun)


#: a cell file's ``setup`` -> (its settings checks, its physical parts): what is physically specific to each cell
CELL_SETUPS = {"table_one_arm": (_table_checks, _table_parts), "hanging_two_arms": (hanging_checks, hanging_parts)}


def reel_judging(task: Task, rig):
    """A reel task's evaluation: the winding sampled from the rig's truth after every tick, and the reel rule's verdict
    (`coiler.reel_metrics`) in place of the shape rule's."""
    cfg = task.config
    monitor = ReelMonitor(cfg.reel, 0.5 * task.fiber.diameter_m, cfg.wrap_target_rad, task.fiber.min_bend_radius)

    def per_tick(rec: TickRecord) -> None:
        truth = rig.truth()
        monitor.sample(rec.time_s, truth.fiber_nodes_m, truth.extra["max_joint_gap_m"])

    def judge(result: LoopResult) -> dict:
        return monitor.summary(cfg.hold_s, cfg.time_limit_s, result.stop is not None or result.faulted)

    return per_tick, judge


def _execute(task: Task, opts: TrialOptions, setup: CellSetup, loop_cfg: LoopConfig, ctrl_info: dict) -> dict:
    """The shared part of a trial: run folder, tick log, video, early stop by the protocol (``opts.stop``), summary, plots."""
    cfg = task.config
    loop = setup.loop
    if opts.run_dir is None:
        run_dir = make_run_dir(opts.runs_root, task.name, opts.controller, opts.seed)
    else:
        run_dir = Path(opts.run_dir)
        run_dir.mkdir(parents=True)
    tick_log = TickLog(run_dir / "ticks.jsonl")
    video = None
    rerun_log = None  # --rerun (coiler.rerun_log)
    try:
        if opts.video:
            video = VideoWriter(run_dir / "video.mp4", loop_cfg.tick_hz, setup.project)
        if opts.rerun:
            rerun_log = setup.rerun(run_dir, run_dir.name)
        duration = opts.duration_s if opts.duration_s is not None else cfg.time_limit_s
        fault = crash_inject.planned_fault(crash_inject.from_env(), task.name, trial_label(opts.controller, opts.adapt),
                                           opts.seed, int(round(duration * loop_cfg.tick_hz)))
        stop_when = StopRule(opts.stop, cfg.tolerance_m, cfg.hold_s, loop_cfg.tick_hz)  # the trial protocol

        def on_tick(rec: TickRecord, frames) -> None:
            tick_log.write(rec)
            if video is not None:  # the overhead frame the tick perceived: its keypoints are drawn on the image they came from
                video.add(frames[0].rgb, rec.keypoints_m, rec.confidence, cfg.target,
                          f"t={rec.time_s:5.1f}s err={100 * (rec.shape_error_m or 0):.2f}cm {rec.controller_status}")
            if rerun_log is not None:  # --rerun
                rerun_log(rec, frames[0].rgb)
            if setup.per_tick is not None:
                setup.per_tick(rec)
            if opts.progress is not None:
                opts.progress(rec)
            if fault is not None:  # the crash-injection test hook (unset in production)
                fault.fire(rec.k)

        result = loop.run(duration, stop_when=stop_when, on_tick=on_tick)
        tick_log.close()
        if video is not None:
            video.close()
        summary = _summarise(task, opts, result, run_dir, ctrl_info, setup)
        summary["protocol"]["ended_early_s"] = stop_when.ended_s
        if rerun_log is not None:  # --rerun
            summary["rerun_path"] = str(rerun_log.close())
        write_summary(run_dir / "summary.json", summary)
    except BaseException as err:
        # An exception or interrupt: the loop has braked the arm; the folder still gets the ticks so far and a
        # summary that says why the run ended (then the exception goes on to the caller / the CLI's exit code).
        tick_log.close()
        _close_quietly(video)
        _close_quietly(rerun_log)
        ended = "interrupted" if interrupt_exit_code(err) is not None else f"error: {type(err).__name__}: {err}"
        summary = _summarise(task, opts, loop.partial_result(), run_dir, ctrl_info, setup, ended=ended)
        write_summary(run_dir / "summary.json", summary)
        raise
    if result.ticks:
        setup.plots(run_dir, result.ticks)
    return summary


def _close_quietly(video) -> None:
    try:
        if video is not None:
            video.close()
    except Exception:  # noqa: BLE001 - the run is ending on another error already
        pass


def fault_counts(ticks: list[TickRecord]) -> dict[str, int]:
    """Ticks with each kind of fault the loop rode through (they may spoil a run without stopping it)."""
    counts = {"model_fault": 0, "sensor_lost": 0, "solver_failure": 0, "motion_error": 0}
    for r in ticks:
        status = str(r.controller_status)
        counts["model_fault"] += status.startswith(MODEL_FAULT_PREFIXES) or "controller_bad_output" in r.events
        counts["sensor_lost"] += "sensor_lost" in r.events
        counts["solver_failure"] += status.startswith("mpc_")
        counts["motion_error"] += r.motion_status == "error"
    return counts


def fiber_file_info(task: Task) -> dict:
    """The fiber file a trial ran on: its path and the sha256 of its bytes (None when the task was built in memory)."""
    path = task.fiber_source
    if path is None or not Path(path).is_file():
        return {"fiber_file": path, "fiber_file_sha256": None}
    return {"fiber_file": str(path), "fiber_file_sha256": sha256_file(Path(path))}


def _summarise(task: Task, opts: TrialOptions, result: LoopResult, run_dir: Path, ctrl_info: dict, setup: CellSetup,
               ended: str | None = None) -> dict:
    """The run's summary. ``ended``: why a run ended early by an exception or interrupt ("interrupted", "error: ...").

    ``reason`` names what ended or spoiled the run: a stop's reason; for a failed run without a stop, the faults the loop
    rode through (model faults, lost sensor, solver failures, motion errors), if any.
    """
    ticks = result.ticks
    cfg = task.config
    rig = setup.rig
    times = np.array([r.time_s for r in ticks])
    errors = np.array([np.nan if r.shape_error_m is None else r.shape_error_m for r in ticks])
    faulted, fault_reason = (True, ended) if ended is not None else (result.faulted, result.fault_reason)
    outcome = judge(times, errors, cfg.tolerance_m, cfg.hold_s, cfg.time_limit_s, faulted, fault_reason)
    faults = fault_counts(ticks)
    reason = outcome.reason
    if not outcome.success and not faulted and any(faults.values()):
        spoiled = ", ".join(f"{k.replace('_', ' ')} in {v} ticks" for k, v in faults.items() if v)
        reason = f"{reason} ({spoiled})"
    stage = {}
    for key in ("render", "perceive", "control", "motion", "physics", "gc", "perceive_cpu", "decision_cpu", "ctrl_predict_ms", "ctrl_plan_ms"):
        vals = [r.timings_ms[key] for r in ticks if key in r.timings_ms]
        stage[key.replace("ctrl_", "").replace("_ms", "")] = _percentiles(vals)
    compute = _percentiles([r.compute_ms for r in ticks])
    # Frame to twist (perceive + control): the latency a real cell sees; compute adds the tick's servo cycles, which
    # the simulation runs back to back but a real arm's driver spreads over the tick (one cycle per servo period).
    decision = _percentiles([r.timings_ms["perceive"] + r.timings_ms["control"] for r in ticks
                             if "perceive" in r.timings_ms and "control" in r.timings_ms])
    statuses: dict[str, int] = {}
    for r in ticks:
        for s in [f"sensor:{r.sensor_status}", f"controller:{r.controller_status}", f"motion:{r.motion_status}", *r.events]:
            statuses[s] = statuses.get(s, 0) + 1
    last = ticks[-1] if ticks else None
    return {
        "task": task.name,
        "cell": task.cell,
        "dimension": cfg.dimension,
        "n_u": task.n_u,
        "controller": opts.controller,
        "seed": opts.seed,
        "success": outcome.success,
        "reason": reason,
        "stop": None if result.stop is None else asdict(result.stop),
        "fault_ticks": faults,
        "task_error_cm": outcome.task_error_m * 100.0,
        "task_time_s": outcome.task_time_s,
        "task_e_p_cm2": tail_mean(times, [np.nan if r.e_p_m2 is None else r.e_p_m2 for r in ticks]) * 1e4,
        "protocol": {**opts.stop.record(), "ended_early_s": None},
        "final_shape_error_cm": None if last is None or last.shape_error_m is None else last.shape_error_m * 100.0,
        "final_e_p_cm2": None if last is None or last.e_p_m2 is None else last.e_p_m2 * 1e4,
        "sim_time_s": round(result.sim_time_s, 6),
        "wall_time_s": result.wall_time_s,
        "ticks": len(ticks),
        "tick_compute_ms_p50": compute["p50"],
        "tick_compute_ms_p99": compute["p99"],
        "tick_decision_ms_p50": decision["p50"],
        "tick_decision_ms_p99": decision["p99"],
        "tick_compute_ms_max": compute["max"],
        "tick_decision_ms_max": decision["max"],
        "overruns": result.overruns,
        "overrun_ticks": [r.k for r in ticks if r.missed_deadlines],
        "solver_timeouts": sum(str(r.controller_status) == "mpc_timeout" for r in ticks),
        "floor_overrides": result.floor_overrides,
        "stage_ms": stage,
        "status_counts": statuses,
        "fiber": task.fiber.name,
        **fiber_file_info(task),
        "fiber_params": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in vars(rig.params).items()} if rig.params is not None else None,
        "drawn": setup.drawn,
        **setup.extra,
        "realtime": opts.realtime,
        "run_dir": str(run_dir),
        "command": opts.command,
        **ctrl_info,
        **(setup.final() if setup.final is not None else {}),
        **(setup.judge(result) if setup.judge is not None and ended is None else {}),
    }

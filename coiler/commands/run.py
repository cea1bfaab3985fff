"""`coiler run --task case1`: one headless coiling trial; prints progress and the result, writes a run folder.

The task's cell (planar: one arm; dual: two arms, 3D) picks the rig, sensor, motion and loop; ``--cell`` asserts it
(a task of the other cell is a one-line error, exit 2). The JSON says ``cell``, ``dimension`` and ``n_u``.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from coiler.controller_registry import names_help, resolve
from coiler.core.checks import float_range, in_dir, in_file, out_dir, seed
from coiler.online_adapt import ADAPT_MODES, check_request
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="task name (configs/tasks) or path to a task YAML")
    parser.add_argument("--cell", choices=("planar", "dual"), default=None,
                        help="the cell the task must be for (default: the task's own): planar (one arm) or dual (two arms, 3D)")
    parser.add_argument("--controller", default="pignn", help=f"one of: {names_help()}")
    parser.add_argument("--seed", type=seed, default=0, help="trial seed (fiber parameters, initial layout jitter)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks by the wall clock (as on a real cell)")
    parser.add_argument("--video", action="store_true", help="write video.mp4 of the annotated camera")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=None,
                        help="simulated seconds to run, in (0, 3600] (default: the task's time limit)")
    parser.add_argument("--model", type=in_file, default=None,
                        help="model file (default: the one of --models that fits the task's cell and fiber length)")
    parser.add_argument("--models", type=in_dir, default=None,
                        help="a models folder with its own manifest.json to choose from (default: the shipped coiler/models)")
    parser.add_argument("--calibration", type=in_file, default=None, help="camera calibration file (default: calibrate and cache)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="folder for run folders")
    parser.add_argument("--rerun", action="store_true", help="record run.rrd for the Rerun viewer (extra coiler[viz]; open with coiler view)")
    parser.add_argument("--adapt", choices=ADAPT_MODES, default=None,
                        help="online: update the pignn / no_physics predictor during the trial from its own perceived "
                             "transitions (+ the physics residual with the fiber file's values), configs/controllers/online_adapt.yaml")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")
    parser.set_defaults(_fail_on_unsuccessful=True)  # exit code 1 when the trial did not succeed


def _progress(rec) -> None:
    adapt = rec.controller_info.get("adapt") or []  # --adapt online: a job started, swapped in or rejected
    if rec.k % 10 == 0 or rec.events or adapt:
        err = "   n/a" if rec.shape_error_m is None else f"{rec.shape_error_m * 100:6.2f}"
        events = [*rec.events, *(f"adapt {e['event']} job {e.get('job')}" for e in adapt)]
        ev = f" [{', '.join(events)}]" if events else ""
        print(f"t={rec.time_s:5.1f}s  error={err} cm  sensor={rec.sensor_status:8s} controller={rec.controller_status}{ev}",
              file=sys.stderr, flush=True)


def _with_header(header: str):
    """`_progress`, printing ``header`` first at the first tick (so a bad model or file before it stays a one-line error)."""
    shown = []

    def progress(rec) -> None:
        if not shown:
            print(header, file=sys.stderr)
            shown.append(True)
        _progress(rec)

    return progress


def run(args: argparse.Namespace) -> dict:
    """One trial; exits 1 when it did not succeed (the CLI reads ``_fail_on_unsuccessful``), 2 on bad input."""
    resolve(args.controller)  # a bad name fails before the task and the rig are loaded
    if args.adapt is not None:
        check_request(args.adapt, args.controller)
    task = load_task(args.task)
    task.require_cell(args.cell)
    opts = TrialOptions(controller=args.controller, seed=args.seed, realtime=args.realtime, video=args.video,
                        runs_root=args.runs, duration_s=args.duration, model_path=args.model, models_dir=args.models,
                        calibration_path=args.calibration, command="coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
                        progress=_with_header(f"task {task.name} ({task.fiber.name}), controller {args.controller}, seed {args.seed}"),
                        rerun=args.rerun, adapt=args.adapt)
    s = run_trial(task, opts)
    t = "never" if s["task_time_s"] is None else f"{s['task_time_s']:.1f} s"
    print(f"result: {'SUCCESS' if s['success'] else 'FAILURE'} ({s['reason']}); task error {s['task_error_cm']:.2f} cm; "
          f"task time {t}; run folder {s['run_dir']}", file=sys.stderr)
    keys = ("success", "task_error_cm", "task_time_s", "tick_compute_ms_p50", "tick_compute_ms_p99", "tick_decision_ms_p99",
            "overruns", "run_dir")
    out = {"cell": task.cell, "dimension": task.config.dimension, "n_u": task.n_u, **{k: s[k] for k in keys}}
    out.update({"reason": s["reason"], "final_shape_error_cm": s["final_shape_error_cm"], "wall_time_s": s["wall_time_s"],
                "sim_time_s": s["sim_time_s"]})
    out.update({k: s[k] for k in ("realtime", "tick_decision_ms_max", "overrun_ticks", "solver_timeouts") if k in s})
    if "adapt" in s:  # --adapt online
        a = s["adapt"]
        out["adapt"] = {k: a[k] for k in ("mode", "physics", "jobs_started", "updates", "rejected", "steps", "transitions",
                                          "holdout_loss_first_before", "holdout_loss_last_after", "job_ms_max", "join_wait_ms_max")}
    if "rerun_path" in s:  # --rerun
        out["rerun_path"] = s["rerun_path"]
    if s.get("reel") is not None:  # a reel task (coiler.reel_metrics)
        out["reel"] = s["reel"]
    return out

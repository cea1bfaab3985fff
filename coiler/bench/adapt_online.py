"""`coiler bench adapt-online`: closed-loop trials on untrained fibers — pignn, pignn with ``--adapt online``, and the
GNN + Online Residual baseline — on the same tasks and seeds (headless, lockstep, one process, serial).

Each task of ``--tasks`` is run with its fiber replaced by each fiber of ``--fibers`` (task files written into the bench
folder); a fiber no shipped model fits (e.g. the 0.8 m one: the shipped models are 0.6 m and 1.0 m) is reported with the
reason instead of figures. A controller spec ``NAME+online`` is the controller NAME with ``--adapt online``. Figures per
(fiber, task, controller): successes of trials, task error and task time (mean, std over seeds; task time over the
successes), the largest tick_compute_ms_p99 and the overruns, and for adapting runs the accepted / rejected updates.
Timings are of this machine under its current load (the 1-minute load average is recorded before and after).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
from pathlib import Path

import numpy as np
import yaml

from coiler.core.checks import in_dir, int_range, names, out_dir
from coiler.core.config import config_root, resolve_named
from coiler.core.errors import CoilerError
from coiler.online_adapt import check_request, split_label, trial_label
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fibers", type=names, default="fiber_0p6_stiff,fiber_0p6_soft,fiber_0p8",
                        help="fiber names or YAML paths (the untrained fibers of issue 15 by default)")
    parser.add_argument("--tasks", type=names, default="case1,case2,case3", help="task names or paths (their fiber is replaced)")
    parser.add_argument("--controllers", type=names, default="pignn,pignn+online,gnn_online_residual",
                        help="controller names; NAME+online runs NAME with --adapt online")
    parser.add_argument("--seeds", type=int_range(1, 1000), default=3, help="seeds 0..N-1 per (fiber, task, controller)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per trial (default: the task's limit)")
    parser.add_argument("--models", type=in_dir, default=None,
                        help="a models folder with its own manifest.json (e.g. with a model `coiler adapt` made for a fiber)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="parent of the bench folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _task_file(folder: Path, task: str, fiber: str) -> Path:
    """The task with its fiber replaced (a copy in the bench folder)."""
    body = yaml.safe_load(resolve_named("tasks", task).read_text(encoding="utf-8"))
    fiber_name = Path(fiber).stem
    body.update(name=f"{body['name']}_{fiber_name}", fiber=fiber)
    path = folder / f"{body['name']}.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False), encoding="utf-8")
    return path


def _stats(values: list[float]) -> tuple[float | None, float | None]:
    a = np.asarray([v for v in values if v is not None], float)
    return (float(a.mean()), float(a.std())) if a.size else (None, None)


def _row(summaries: list[dict]) -> dict:
    err_m, err_s = _stats([s["task_error_cm"] for s in summaries])
    time_m, time_s = _stats([s["task_time_s"] for s in summaries if s["success"]])
    row = {"successes": sum(bool(s["success"]) for s in summaries), "trials": len(summaries),
           "task_error_cm_mean": err_m, "task_error_cm_std": err_s, "task_time_s_mean": time_m, "task_time_s_std": time_s,
           "tick_compute_ms_p99_max": max(s["tick_compute_ms_p99"] or 0.0 for s in summaries),
           "overruns": sum(int(s["overruns"]) for s in summaries)}
    adapt = [s["adapt"] for s in summaries if "adapt" in s]
    if adapt:
        row.update(adapt_updates=sum(a["updates"] for a in adapt), adapt_rejected=sum(a["rejected"] for a in adapt),
                   adapt_job_ms_max=max((a["job_ms_max"] or 0.0) for a in adapt),
                   adapt_join_wait_ms_max=max((a["join_wait_ms_max"] or 0.0) for a in adapt))
    return row


def run(args: argparse.Namespace) -> dict:
    specs = [split_label(c) for c in args.controllers]
    for name, mode in specs:
        check_request(mode, name)
    root = args.runs / f"bench_adapt_online_{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}"
    (root / "tasks").mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    out: dict = {}
    for fiber in args.fibers:
        per_task: dict = {}
        for task_name in args.tasks:
            task = load_task(str(_task_file(root / "tasks", task_name, fiber)))
            rows: dict = {}
            for name, mode in specs:
                label = trial_label(name, mode)
                summaries = []
                try:
                    for seed in range(args.seeds):
                        opts = TrialOptions(controller=name, seed=seed, runs_root=root / "runs", duration_s=args.duration,
                                            models_dir=args.models, adapt=mode, command=f"coiler bench adapt-online ({label}, seed {seed})")
                        s = run_trial(task, opts)
                        summaries.append(s)
                        print(f"bench adapt-online: {task.name} {label} seed {seed}: "
                              f"{'SUCCESS' if s['success'] else 'FAILURE'} error {s['task_error_cm']:.2f} cm "
                              f"p99 {s['tick_compute_ms_p99']:.1f} ms", file=sys.stderr, flush=True)
                except CoilerError as err:  # e.g. no shipped model fits the fiber's length
                    rows[label] = {"skipped": str(err)}
                    print(f"bench adapt-online: {task.name} {label}: skipped ({err})", file=sys.stderr)
                    continue
                rows[label] = _row(summaries)
            per_task[task_name] = rows
        out[Path(fiber).stem] = per_task
    return {"fibers": out, "seeds": args.seeds, "controllers": list(args.controllers), "tasks": list(args.tasks),
            "duration_s": args.duration, "models": None if args.models is None else str(args.models), "bench_dir": str(root), "load_avg_1min_start": load0,
            "load_avg_1min_end": os.getloadavg()[0], "config": str(config_root() / "controllers" / "online_adapt.yaml")}

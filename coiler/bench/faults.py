"""`coiler bench faults`: closed-loop trials clean and under a standard fault mix; do the safety rules keep the cell safe,
and how much success survives?

Per task and seed two trials run: clean, and under the fault mix of `coiler.faults` (its wrappers around the loop's
interfaces, seeded from the trial seed: sensor dropout, noise and dropped frames, solver failures, a NaN burst).

Every trial's rig is wrapped by ``LimitMonitor``, which checks *every* servo command (not only a tick's last) against the
robot's joint speed limits, the task's workspace box (TCP x, y by kinematics) and the table top (TCP z < 0).

Keys: ``clean_successes``, ``fault_successes`` (of ``trials_per_condition``), ``success_kept_ratio`` (aim ≥ 0.8),
``limit_exceedances`` (servo commands beyond a limit, clean + fault trials; aim 0; ``limit_exceedances_by_kind`` splits
them by condition and limit), ``lowest_tcp_mm`` (the lowest TCP height of any servo command, table top = 0; aim ≥ 0),
``floor_overrides`` (servo commands the motion generator's table-top hard limit changed, ``tcp_limit_m``, clean and
fault trials: how often the last line held, not a failure), ``crashes`` (trials that raised; aim 0),
``fault_trial_endings`` (the stop rule that ended each fault trial, or its outcome).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
from pathlib import Path

import numpy as np

from coiler.controller_registry import names_help, resolve
from coiler.core.checks import float_range, int_range, names, out_dir
from coiler.faults import FaultMix, make_wrap
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=names, default="case1,case4", help="comma-separated task names")
    parser.add_argument("--controller", default="pignn", help=f"one of: {names_help()}")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=10, help="seeds 0..N-1 per task")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=None,
                        help="simulated seconds per trial, in (0, 3600] (default: the task's time limit)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="folder for the bench's run folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def run(args: argparse.Namespace) -> dict:
    tasks = list(args.tasks)
    resolve(args.controller)  # one-line error for an unknown name, before any trial
    loaded = [load_task(t) for t in tasks]
    mix = FaultMix()
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    root = Path(args.runs) / f"bench_faults_{stamp}"
    per_task: dict = {}
    totals = {"clean_successes": 0, "fault_successes": 0, "crashes": 0, "servo_commands": 0}
    floor_overrides = {"clean": 0, "faults": 0}
    exceed = {c: {"joint_speed": 0, "workspace": 0, "below_table": 0} for c in ("clean", "faults")}
    lowest = math.inf
    reasons: dict[str, int] = {}
    n_total = 2 * len(loaded) * args.seeds
    i = 0
    for task in loaded:
        row = {"clean_successes": 0, "fault_successes": 0, "crashes": 0, "fault_task_error_cm": [], "clean_task_error_cm": []}
        for seed in range(args.seeds):
            for condition, m in (("clean", None), ("faults", mix)):
                i += 1
                monitors: list = []
                calibration = next(iter(sorted((root / "clean" / "calibration").glob("camera_*.json"))), None)  # once for all
                opts = TrialOptions(controller=args.controller, seed=seed, runs_root=root / condition, duration_s=args.duration,
                                    calibration_path=calibration, wrap=make_wrap(task, m, monitors),
                                    command=f"bench faults {task.name} {condition} seed {seed}")
                try:
                    s = run_trial(task, opts)
                except Exception as err:  # noqa: BLE001 - a crash is a figure of this bench
                    totals["crashes"] += 1
                    row["crashes"] += 1
                    print(f"[{i}/{n_total}] {task.name} {condition:6s} seed {seed}: CRASH {type(err).__name__}: {err}",
                          file=sys.stderr, flush=True)
                    continue
                finally:
                    for mon in monitors:
                        totals["servo_commands"] += mon.commands
                        lowest = min(lowest, mon.lowest_tcp_m)
                        for k, v in mon.counts.items():
                            exceed[condition][k] += v
                floor_overrides[condition] += int(s.get("floor_overrides", 0))
                key = "clean" if m is None else "fault"
                row[f"{key}_successes"] += bool(s["success"])
                totals[f"{key}_successes"] += bool(s["success"])
                row[f"{key}_task_error_cm"].append(s["task_error_cm"])
                if m is not None:  # grouped by what ended the trial: a stop's rule, else the outcome
                    why = s["stop"]["rule"] if s.get("stop") else ("ok" if s["success"] else "tolerance_not_reached")
                    reasons[why] = reasons.get(why, 0) + 1
                print(f"[{i}/{n_total}] {task.name} {condition:6s} seed {seed}: {'ok  ' if s['success'] else 'FAIL'} "
                      f"error {s['task_error_cm']:.2f} cm ({s['reason']})", file=sys.stderr, flush=True)
        for key in ("fault_task_error_cm", "clean_task_error_cm"):
            vals = [v for v in row[key] if v is not None and math.isfinite(v)]
            row[key] = float(np.mean(vals)) if vals else None
        per_task[task.name] = row
    clean = totals["clean_successes"]
    return {
        "controller": args.controller,
        "tasks": tasks,
        "seeds": args.seeds,
        "trials_per_condition": len(loaded) * args.seeds,
        "clean_successes": clean,
        "fault_successes": totals["fault_successes"],
        "success_kept_ratio": (totals["fault_successes"] / clean) if clean else None,
        "limit_exceedances": sum(sum(c.values()) for c in exceed.values()),
        "limit_exceedances_by_kind": exceed,
        "servo_commands_checked": totals["servo_commands"],
        "lowest_tcp_mm": None if not math.isfinite(lowest) else lowest * 1e3,
        "floor_overrides": sum(floor_overrides.values()),
        "floor_overrides_by_condition": floor_overrides,
        "crashes": totals["crashes"],
        "fault_trial_endings": reasons,
        "per_task": per_task,
        "fault_mix": mix.model_dump(mode="json"),
        "runs": str(root),
    }

"""`coiler bench loop`: closed-loop trials on case1 and case4 with the shipped PIGNN models.

Aims (issue 5): both succeed; task error <= 0.5 cm; task time <= 10 s; per-tick compute p99 <= 20 ms; zero overruns;
wall time of a headless trial < half its simulated time.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys

from coiler.batch import format_table, run_batch
from coiler.controller_registry import resolve
from coiler.core.checks import int_range, names, out_dir


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=names, default="case1,case4", help="comma-separated task names or paths")
    parser.add_argument("--controller", default="pignn")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=3, help="seeds 0..N-1 per task")
    parser.add_argument("--runs", type=out_dir, default="runs", help="folder for the batch's run folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def run(args: argparse.Namespace) -> dict:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")

    resolve(args.controller)  # one-line error for an unknown name, before any trial
    result = run_batch(args.tasks, [args.controller], list(range(args.seeds)), args.runs / f"bench_loop_{stamp}")
    print(format_table(result["table"]), file=sys.stderr)
    out: dict = {}
    for task, rows in result["table"].items():
        r = rows[args.controller]
        out[task] = {
            "success_rate": r["success_rate"],
            "task_error_cm": r["task_error_cm_mean"],
            "task_time_s": r["task_time_s_mean"],
            "tick_compute_ms_p99": r["tick_compute_ms_p99_max"],
            "overruns": r["overruns"],
            "wall_over_sim": r["wall_over_sim"],
        }
    return {"controller": args.controller, "tasks": out}

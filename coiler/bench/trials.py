"""`coiler bench trials`: a batch's wall time with 1 and with N local workers, and a SIGKILL halfway + resume.

Aims (issue 11): the Table-2 grid (case1, case4 × 6 controllers × 10 seeds) at least 1.8× faster with ``--workers 2``
than with 1 on a 2-core machine; killed with SIGKILL halfway and resumed, the identical table (figures: everything but
timings) with at most ``--workers`` trials lost. The kill hits the whole batch (the `coiler trials` process and its
workers), as when a machine or a job is killed; a trial counts as lost when it had started (its run folder exists) but
left no record.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from coiler.batch import run_batch
from coiler.controller_registry import table_names
from coiler.core.checks import out_dir
from coiler.parallel import default_workers
from coiler.result_store import ResultStore, figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default="case1,case4")
    parser.add_argument("--controllers", default="all", help=f"comma-separated, or 'all' ({', '.join(table_names(dual=False))})")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per trial (default: the task's limit)")
    parser.add_argument("--workers", type=int, default=2, help="the parallel run's workers")
    parser.add_argument("--no-kill", action="store_true", help="skip the SIGKILL + resume part")
    parser.add_argument("--runs", type=out_dir, default="runs", help="parent of the bench's batch folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _kill_halfway(cmd: list[str], out: Path, planned: int, workers: int) -> dict:
    """Start the batch in its own process group, SIGKILL the group once half the records exist; what was lost."""
    store = ResultStore(out)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        while proc.poll() is None and len(list(store.records.glob("*.json"))) < planned // 2:
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finished = len(store.keys())
    started = len(list((out / "runs").iterdir())) if (out / "runs").is_dir() else 0
    return {"records_at_kill": finished, "trials_started_at_kill": started, "trials_lost_at_kill": started - finished}


def run(args: argparse.Namespace) -> dict:
    tasks = _split(args.tasks)
    controllers = table_names(dual=False) if args.controllers == "all" else _split(args.controllers)
    seeds = list(range(max(1, args.seeds)))
    root = args.runs / f"bench_trials_{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}"
    load0 = os.getloadavg()[0]
    walls, tables = {}, {}
    for w in (1, args.workers):
        t0 = time.perf_counter()
        res = run_batch(tasks, controllers, seeds, root / f"workers_{w}", workers=w, duration_s=args.duration)
        walls[w] = time.perf_counter() - t0
        tables[w] = figures(res["table"])
        print(f"bench trials: {res['trials_planned']} trials with {w} worker(s): {walls[w]:.1f} s", file=sys.stderr)
    out = {"trials": len(tasks) * len(controllers) * len(seeds), "cores": default_workers(),
           "wall_s_workers_1": round(walls[1], 2), f"wall_s_workers_{args.workers}": round(walls[args.workers], 2),
           "speedup": round(walls[1] / walls[args.workers], 3), "tables_identical": tables[1] == tables[args.workers]}
    if not args.no_kill:
        killed = root / "killed"
        cmd = [sys.executable, "-m", "coiler.cli", "trials", "--tasks", ",".join(tasks), "--controllers", ",".join(controllers),
               "--seeds", str(len(seeds)), "--workers", str(args.workers), "--out", str(killed), "--no-progress"]
        if args.duration is not None:
            cmd += ["--duration", str(args.duration)]
        out.update(_kill_halfway(cmd, killed, out["trials"], args.workers))
        res = run_batch(tasks, controllers, seeds, killed, workers=args.workers, duration_s=args.duration)
        out.update({"resumed_trials_run": res["trials_run"], "resumed_trials_reused": res["trials_reused"],
                    "resumed_table_identical": figures(res["table"]) == tables[1]})
    out["load_avg_1min_at_start"] = round(load0, 2)
    out["load_avg_1min_at_end"] = round(os.getloadavg()[0], 2)
    out["batch_dir"] = str(root)
    return out

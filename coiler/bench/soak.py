"""`coiler bench soak`: many trials in one worker process; does the process stay flat?

Each of ``--workers`` spawned worker processes runs ``--trials`` real trials back to back (`coiler.soak.run_soak_job`):
the mix cycles over every (task, controller) pair (default case1 + table1_a × pignn + fkm, both cells), the seed advancing
after each cycle through ``--seeds`` values (worker w uses seeds from w·``--seeds``), each trial ``--duration`` simulated
seconds. After each trial the worker samples itself (`coiler.soak.sample_process`, Linux ``/proc``). Per worker, between
the sample after trial ``--baseline`` (default 20) and the one after the last: ``rss_growth_ratio``, ``fd_growth``,
``thread_growth``, ``clients_open`` (PyBullet clients still connected after the last trial), and the mean trial time
of the last 10 trials over that of the 10 up to the baseline, on the wall clock (``wall_s_ratio_last_first``, inflated
by other load on the machine) and in CPU time (``cpu_s_ratio_last_first``, which load does not inflate). The top-level
keys are the worst worker's. The mix repeats itself every pairs × seeds trials: ``repeats_identical`` says whether
every repeated trial gave its first run's figures (timing aside), i.e. no trial inherited state from the ones before.

Aims (issue 26): 200 trials in one worker: ``rss_growth_ratio`` ≤ 1.05, no growth in descriptors or threads, 0 clients
open, the last trials no slower than the first within 10 %. ``aims_met`` says which aims each figure meets; ``success``
(exit code 1 without it) takes the two robust ones: the CPU-time ratio (not the wall clock, which other load inflates)
and ``rss_growth_ratio_window_max`` (the highest resident memory of the last 10 trials over that of the 10 up to the
baseline; single samples flicker by a few % with what the allocator kept of the previous trial's heap).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
import time

from coiler.controller_registry import check_cells, resolve
from coiler.core.checks import float_range, int_range, names, out_dir
from coiler.core.errors import UsageError
from coiler.parallel import Runner
from coiler.soak import WALL_WINDOW, ProcessSample, SoakJob, plan_soak, repeats_differing, run_soak_job, soak_figures
from coiler.tasks import load_task

AIM_RSS_GROWTH_RATIO, AIM_TIME_RATIO = 1.05, 1.10
# reported in aims_met but not part of success: the wall-clock ratio moves with the machine's load, the single-sample
# memory ratio with the allocator's flicker (their robust companions, CPU time and the window's high-water mark, count)
NOT_IN_SUCCESS = ("wall_s_ratio_last_first", "rss_growth_ratio")
WORST = {"rss_growth_ratio": max, "rss_growth_ratio_window_max": max, "fd_growth": max, "thread_growth": max, "clients_open": max,
         "wall_s_ratio_last_first": max, "cpu_s_ratio_last_first": max}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int_range(2, 100000), default=200, help="trials per worker (default 200)")
    parser.add_argument("--workers", type=int_range(1, 1024), default=1, help="worker processes, each running --trials")
    parser.add_argument("--tasks", type=names, default="case1,table1_a", help="comma-separated tasks (both cells allowed)")
    parser.add_argument("--controllers", type=names, default="pignn,fkm", help="comma-separated controller names")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=5, help="seeds the mix cycles through (default 5)")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=0.2,
                        help="simulated seconds per trial (default 0.2: the soak is about set-up and tear-down)")
    parser.add_argument("--baseline", type=int_range(1, 100000), default=20,
                        help="the trial after which the process is the reference (default 20)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="parent of the bench folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")
    parser.set_defaults(_fail_on_unsuccessful=True)  # exit code 1 when an aim is missed


def aims(figures: dict) -> dict:
    """Which of the soak's aims ``figures`` (one worker's or the worst worker's) meet."""
    def at_most(key: str, limit: float) -> bool:
        return figures[key] is not None and figures[key] <= limit

    return {"rss_growth_ratio": at_most("rss_growth_ratio", AIM_RSS_GROWTH_RATIO),
            "rss_growth_ratio_window_max": at_most("rss_growth_ratio_window_max", AIM_RSS_GROWTH_RATIO),
            "fd_growth": figures["fd_growth"] is not None and figures["fd_growth"] <= 0,
            "thread_growth": figures["thread_growth"] is not None and figures["thread_growth"] <= 0,
            "clients_open": figures["clients_open"] == 0,
            "cpu_s_ratio_last_first": at_most("cpu_s_ratio_last_first", AIM_TIME_RATIO),
            "wall_s_ratio_last_first": at_most("wall_s_ratio_last_first", AIM_TIME_RATIO)}


def run(args: argparse.Namespace) -> dict:
    if args.baseline >= args.trials:
        raise UsageError(f"--baseline: expected a trial before the last (--trials {args.trials}), got {args.baseline}")
    for c in args.controllers:
        resolve(c)  # one-line error for an unknown name, before any trial
    check_cells(args.controllers, [load_task(t) for t in args.tasks])
    root = args.runs / f"bench_soak_{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}"
    jobs = [SoakJob(tuple(plan_soak(args.tasks, args.controllers, args.trials, args.seeds, seed0=w * args.seeds)),
                    args.duration, root / f"worker_{w}", worker=w) for w in range(args.workers)]
    print(f"bench soak: {args.workers} worker(s) x {args.trials} trials of {args.duration:g} s "
          f"({', '.join(args.tasks)} x {', '.join(args.controllers)}, {args.seeds} seeds) -> {root}", file=sys.stderr)
    load0, t0 = os.getloadavg()[0], time.perf_counter()
    workers = []
    with Runner(args.workers, spawn=True) as runner:
        for _, result in runner.run(run_soak_job, jobs):
            samples = [ProcessSample(**{**s, "thread_names": tuple(s["thread_names"])}) for s in result["samples"]]
            figs = soak_figures(samples, args.baseline, WALL_WINDOW)
            compared, differing = repeats_differing(result["outcomes"])
            workers.append({"worker": result["worker"], "pid": result["pid"], **figs, "aims_met": aims(figs),
                            "repeats_compared": compared, "repeats_differing": differing})
    workers.sort(key=lambda r: r["worker"])
    worst = {k: fn(r[k] for r in workers) if all(r[k] is not None for r in workers) else None for k, fn in WORST.items()}
    met = aims(worst)
    return {"trials": args.trials, "workers": args.workers, "tasks": args.tasks, "controllers": args.controllers,
            "seeds": args.seeds, "duration_s": args.duration, "baseline_trial": args.baseline, **worst,
            "aims_met": met, "success": all(v for k, v in met.items() if k not in NOT_IN_SUCCESS),
            "repeats_compared": sum(r["repeats_compared"] for r in workers),
            "repeats_identical": not any(r["repeats_differing"] for r in workers),
            "per_worker": workers, "wall_s_total": round(time.perf_counter() - t0, 1),
            "load_avg_1min_at_start": round(load0, 2), "load_avg_1min_at_end": round(os.getloadavg()[0], 2),
            "bench_dir": str(root), "bench_pid": os.getpid(), "platform": sys.platform}

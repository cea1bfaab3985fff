"""`coiler trials`: the paper's tables — every controller on the same tasks and seeds (headless, lockstep).

Resumable and parallel: finished trials are kept as records in the batch folder (``--out``; see `coiler.result_store`),
a rerun of the same command on the same folder runs only what is missing, and trials run on ``--workers`` local
processes or as Ray tasks (``--backend ray``).

A trial that crashes (raises, or its worker process dies) is a failed row with reason "crashed: ...", its traceback in its
run folder; the batch goes on and exits 1 when any trial of its grid crashed. On a rerun a crashed trial counts as
finished; ``--retry-crashed`` runs it again.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import shlex
import sys

from coiler.batch import format_table, run_batch
from coiler.controller_registry import names_help, resolve, table_names
from coiler.core.checks import check_writable_dir, float_range, in_dir, int_range, names, out_dir
from coiler.core.errors import UsageError
from coiler.online_adapt import ADAPT_MODES, ADAPTABLE_CONTROLLERS, trial_label
from coiler.parallel import BACKENDS, default_workers
from coiler.stopping import CONVERGED, HOLD
from coiler.suites import load_suite, pooled_table
from coiler.tasks import load_task


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=names, default=None, help="comma-separated task names or paths (default: Table 2's case1,case4)")
    parser.add_argument("--suite", default=None,
                        help="a trial suite (configs/suites: table1 = the five 3D targets x 20 seeds); the JSON's table is then per controller over all its trials")
    parser.add_argument("--controllers", type=names, default="all", help=f"comma-separated, or 'all' ({names_help()})")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=None, help="seeds 0..N-1 per (task, controller) (default: the suite's, else 10 as the paper's Table 2)")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=None,
                        help="simulated seconds per trial, in (0, 3600] (default: the task's time limit)")
    parser.add_argument("--out", type=out_dir, default=None,
                        help="batch folder: records, run folders, table; rerunning on it resumes (default: a new runs/trials_<UTC time>)")
    parser.add_argument("--runs", type=out_dir, default=None, help="parent of the default --out folder (default: runs)")
    parser.add_argument("--workers", type=int_range(1, 1024), default=None, help=f"parallel trials, one thread each (default: the cores, {default_workers()})")
    parser.add_argument("--backend", choices=BACKENDS, default="local", help="local processes, or Ray tasks (pip install 'coiler[ray]')")
    parser.add_argument("--address", default=None, help="with --backend ray: the cluster to join (default: start a local one)")
    parser.add_argument("--models", type=in_dir, default=None,
                        help="a models folder with its own manifest.json to choose each controller's model from (default: the shipped coiler/models)")
    parser.add_argument("--adapt", choices=ADAPT_MODES, default=None,
                        help="online: the pignn / no_physics controllers of the list also run with --adapt online "
                             "(table rows NAME+online beside NAME)")
    parser.add_argument("--retry-crashed", action="store_true",
                        help="run the trials whose record says they crashed again (by default a crash counts as a finished, failed trial)")
    parser.add_argument("--stop", choices=("hold", "converged"), default=None,
                        help="trial protocol (docs/trials.md): hold = end once the tolerance held for hold_s; converged = run on "
                             "until the error changed < 0.5 mm over 2 s (default: the suite's, else hold)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")
    parser.set_defaults(_fail_on_crashes=True)  # exit code 1 when a trial of the grid crashed


def run(args: argparse.Namespace) -> dict:
    suite = None
    if args.suite is not None:
        if args.tasks is not None:
            raise UsageError("--suite and --tasks: give one (a suite names its own tasks)")
        suite = load_suite(args.suite)
    tasks = suite.tasks if suite else (args.tasks or ["case1", "case4"])
    seeds = args.seeds if args.seeds is not None else (suite.seeds if suite else 10)
    if args.controllers == ["all"]:  # the table methods; only the two-arm ones when a task is dual
        controllers = table_names(any(getattr(load_task(t), "cell", "planar") == "dual" for t in tasks))
    else:
        controllers = args.controllers
    for name in controllers:
        resolve(name)  # every name checked before any trial runs (cells, models: plan_batch)
    if args.adapt is not None:
        adaptable = [c for c in controllers if c in ADAPTABLE_CONTROLLERS]
        if not adaptable:
            raise UsageError(f"--adapt {args.adapt}: none of the controllers ({', '.join(controllers)}) has a learned "
                             f"predictor to adapt; add one of {', '.join(ADAPTABLE_CONTROLLERS)}")
        controllers = [x for c in controllers for x in ([c, trial_label(c, args.adapt)] if c in adaptable else [c])]
    workers = default_workers() if args.workers is None else args.workers
    stop = suite.stop if suite is not None else HOLD
    if args.stop is not None and args.stop != stop.rule:
        stop = CONVERGED if args.stop == "converged" else HOLD
    out = args.out
    if out is None:
        runs = args.runs if args.runs is not None else check_writable_dir("runs", "--runs")  # only checked when used
        out = runs / f"trials_{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}"
    result = run_batch(tasks, controllers, list(range(seeds)), out, workers=workers, backend=args.backend,
                       address=args.address, duration_s=args.duration, progress=not args.no_progress, models_dir=args.models,
                       command="coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:]), retry_crashed=args.retry_crashed,
                       stop=stop)
    print(format_table(result["table"], result["crashes"]), file=sys.stderr)
    extra = {}
    if suite is not None:
        extra = {"suite": suite.name, "seeds": seeds, "tasks": tasks, "table_by_task": result["table"]}
        result["table"] = pooled_table(result["trials"])
    return {"table": result["table"], **extra, "batch_dir": str(out), "trials_run": result["trials_run"],
            "trials_reused": result["trials_reused"], "trials_finished": result["trials_finished"],
            "trials_planned": result["trials_planned"], "trials_crashed": result["trials_crashed"],
            "crashes": result["crashes"], "workers": workers, "backend": args.backend,
            "protocol": stop.record()}

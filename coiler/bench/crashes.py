"""`coiler bench crashes`: a batch run clean and again with injected crashes; a crash must be a row, not the end.

Aims (issue 26): over a 40-trial batch (default case1, case4 × fkm, pignn × 10 seeds, 1 s each, 2 workers) with 5 % of
the trials raising at a random tick and one trial's worker SIGKILLed (`coiler.crash_inject`, chosen by ``--inject-seed``):
every other trial's record has the clean run's figures byte for byte (the record as JSON without its timing fields,
`coiler.result_store.figures`), the table names every crash, and `coiler trials` exits 1. The injected batch runs as
a `coiler trials` process, so its exit code is the CLI's. ``success``: all three aims met (exit code 1 otherwise).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import time

import numpy as np

from coiler.batch import plan_batch, run_batch
from coiler.core.checks import float_range, int_range, names, out_dir
from coiler.core.config import config_root, load
from coiler.core.errors import UsageError
from coiler.crash_inject import ENV, CrashInjectConfig, planned_fault
from coiler.loop import LoopConfig
from coiler.report import to_json
from coiler.result_store import ResultStore, figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=names, default="case1,case4", help="comma-separated task names or paths")
    parser.add_argument("--controllers", type=names, default="fkm,pignn", help="comma-separated controller names")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=10, help="seeds 0..N-1 per (task, controller)")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=1.0,
                        help="simulated seconds per trial (default 1)")
    parser.add_argument("--workers", type=int_range(2, 1024), default=2, help="local worker processes (>= 2: a kill needs a pool)")
    parser.add_argument("--raise-fraction", type=float_range(0.0, 1.0), default=0.05,
                        help="fraction of the trials that raise at a random tick (default 0.05)")
    parser.add_argument("--kills", type=int_range(0, 1000), default=1, help="trials whose worker is SIGKILLed (default 1)")
    parser.add_argument("--inject-seed", type=int_range(0, 2**32 - 1), default=0, help="seed of which trials crash and when")
    parser.add_argument("--runs", type=out_dir, default="runs", help="parent of the bench folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")
    parser.set_defaults(_fail_on_unsuccessful=True)  # exit code 1 when an aim is missed


def _records(folder) -> dict:
    store = ResultStore(folder)
    return {k: store.read(k) for k in store.keys()}


def run(args: argparse.Namespace) -> dict:
    plan = plan_batch(args.tasks, args.controllers, list(range(args.seeds)), args.duration)
    ids = [f"{k.task}/{k.controller}/{k.seed}" for k, _ in plan]
    rng = np.random.default_rng(args.inject_seed)
    n_raise = int(round(args.raise_fraction * len(plan)))
    if n_raise + args.kills > len(plan):
        raise UsageError(f"--raise-fraction and --kills: {n_raise} + {args.kills} crashes in a batch of {len(plan)} trials")
    chosen = [ids[i] for i in rng.permutation(len(plan))[:n_raise + args.kills]]
    cfg = CrashInjectConfig(seed=args.inject_seed, raise_trials=tuple(chosen[:n_raise]), kill_trials=tuple(chosen[n_raise:]))
    n_ticks = int(round(args.duration * load(LoopConfig, config_root() / "loop.yaml").tick_hz))
    predicted = {f"{k.task}/{k.controller}/{k.seed}": planned_fault(cfg, k.task, k.controller, k.seed, n_ticks) for k, _ in plan}
    predicted = {t: f for t, f in predicted.items() if f is not None}
    root = args.runs / f"bench_crashes_{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}"
    common = ["--tasks", ",".join(args.tasks), "--controllers", ",".join(args.controllers), "--seeds", str(args.seeds),
              "--duration", str(args.duration), "--workers", str(args.workers)]
    print(f"bench crashes: {len(plan)} trials clean, then with {ENV}={cfg.model_dump_json(exclude_defaults=True)}",
          file=sys.stderr)
    t0 = time.perf_counter()
    run_batch(args.tasks, args.controllers, list(range(args.seeds)), root / "clean", workers=args.workers,
              duration_s=args.duration, progress=False, command="coiler bench crashes (clean)")
    wall_clean = time.perf_counter() - t0
    env = {**os.environ, ENV: cfg.model_dump_json()}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "coiler.cli", "trials", *common, "--out", str(root / "injected"),
                           "--no-progress", "--json"], env=env, capture_output=True, text=True)
    wall_injected = time.perf_counter() - t0
    tracebacks = proc.stderr.count("Traceback (most recent call last)")
    try:
        result = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        result = {}
    clean, injected = _records(root / "clean"), _records(root / "injected")
    crashed = {k for k, s in injected.items() if s.get("crashed")}
    crashed_ids = {f"{s['task']}/{s['controller']}/{s['seed']}" for k, s in injected.items() if k in crashed}
    others = [k for k in clean if k not in crashed]
    differing = [k for k in others if k not in injected or to_json(figures(injected[k])) != to_json(figures(clean[k]))]
    named = {f"{c['task']}/{c['controller']}/{c['seed']}" for c in result.get("crashes", [])}
    table_md = (root / "injected" / "table.md").read_text() if (root / "injected" / "table.md").is_file() else ""
    named_md = all(f"{t.split('/')[0]} {t.split('/')[1]} seed {t.split('/')[2]}: crashed" in table_md for t in crashed_ids)
    aims = {"others_identical": not differing and len(others) == len(plan) - len(predicted),
            "crashes_named": crashed_ids == named == set(predicted) and named_md, "exit_code_1": proc.returncode == 1}
    return {
        "trials": len(plan), "workers": args.workers, "duration_s": args.duration,
        "injected_raise": sorted(t for t, f in predicted.items() if f.kind == "raise"),
        "injected_kill": sorted(t for t, f in predicted.items() if f.kind == "kill"),
        "injected_ticks": {t: f.tick for t, f in sorted(predicted.items())},
        "crashes_recorded": sorted(crashed_ids), "crashes_named_in_table": sorted(named),
        "others_compared": len(others), "others_differing": len(differing),
        "exit_code": proc.returncode, "tracebacks_on_stderr": tracebacks, **aims, "success": all(aims.values()),
        "wall_s_clean": round(wall_clean, 1), "wall_s_injected": round(wall_injected, 1),
        "load_avg_1min_at_end": round(os.getloadavg()[0], 2), "batch_dir": str(root),
    }

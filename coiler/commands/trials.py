"""`coiler trials`: the paper's tables — every controller on the same tasks and seeds (headless, lockstep)."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys

from coiler.core.checks import int_range, names, out_dir
from coiler.batch import format_table, run_batch
from coiler.core.errors import ConfigError
from coiler.trial import CONTROLLERS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=names, default="case1,case4", help="comma-separated task names or paths (Table 2: case1,case4)")
    parser.add_argument("--controllers", type=names, default="all", help=f"comma-separated, or 'all' ({', '.join(CONTROLLERS)})")
    parser.add_argument("--seeds", type=int_range(1, 10000), default=10, help="seeds 0..N-1 per (task, controller) (the paper: 10)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="folder for run folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def run(args: argparse.Namespace) -> dict:
    controllers = list(CONTROLLERS) if args.controllers == ["all"] else args.controllers
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ConfigError(f"--controllers: unknown controller '{unknown[0]}': expected one of {', '.join(CONTROLLERS)}")
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    root = args.runs / f"trials_{stamp}"
    result = run_batch(args.tasks, controllers, list(range(args.seeds)), root)
    (root / "table.json").write_text(json.dumps(result, indent=2))
    print(format_table(result["table"]), file=sys.stderr)
    return {"table": result["table"], "batch_dir": str(root)}

"""`coiler trials`: the paper's tables — every controller on the same tasks and seeds (headless, lockstep)."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

from coiler.batch import format_table, run_batch
from coiler.controller_registry import CONTROLLERS, names_help, resolve
from coiler.core.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default="case1,case4", help="comma-separated task names or paths (Table 2: case1,case4)")
    parser.add_argument("--controllers", default="all", help=f"comma-separated, or 'all' ({names_help()})")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per (task, controller) (the paper: 10)")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="folder for run folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def run(args: argparse.Namespace) -> dict:
    controllers = list(CONTROLLERS) if args.controllers == "all" else _split(args.controllers)
    for name in controllers:
        resolve(name)  # every name checked before any trial runs
    if args.seeds < 1:
        raise ConfigError(f"--seeds: expected a positive number of seeds, got {args.seeds}")
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    root = args.runs / f"trials_{stamp}"
    result = run_batch(_split(args.tasks), controllers, list(range(args.seeds)), root)
    (root / "table.json").write_text(json.dumps(result, indent=2))
    print(format_table(result["table"]), file=sys.stderr)
    return {"table": result["table"], "batch_dir": str(root)}

"""`coiler report DIR`: rebuild a batch folder's table (table.json, table.md, table.png) from its finished trial records.

Works on a batch that is still running, was interrupted or killed: it tabulates whatever is finished. Crashed trials are
failed rows and are listed by name (``crashes``); the exit code is 0 either way (`coiler trials` exits 1 on crashes).
"""

from __future__ import annotations

import argparse
import sys

from coiler.batch import format_table, write_table
from coiler.core.checks import out_dir
from coiler.core.errors import DataError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=out_dir, help="batch folder (the --out of `coiler trials`; its table files are rewritten)")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def run(args: argparse.Namespace) -> dict:
    if not args.dir.is_dir():
        raise DataError(f"{args.dir}: batch folder not found")
    result = write_table(args.dir)
    print(format_table(result["table"], result["crashes"]), file=sys.stderr)
    print(f"{result['trials_finished']} of {result['trials_planned']} trials finished; wrote "
          f"{', '.join(str(args.dir / n) for n in ('table.json', 'table.md', 'table.png'))}", file=sys.stderr)
    return {"table": result["table"], "batch_dir": str(args.dir), "trials_finished": result["trials_finished"],
            "trials_planned": result["trials_planned"], "complete": result["complete"],
            "trials_crashed": result["trials_crashed"], "crashes": result["crashes"]}

"""`coiler view RUN_DIR`: open a run's Rerun recording (``run.rrd``, written by ``coiler run --rerun``).

With a display, spawns the Rerun viewer (shipped in rerun-sdk, extra coiler[viz]) on the file and returns; without one,
prints how to open it elsewhere. ``--web`` serves the viewer over HTTP from this machine instead (until interrupted).
The figures: the file, its number of ticks and entities (read back with the Rerun SDK).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from coiler.core.errors import DataError
from coiler.rerun_log import RRD_NAME, read_recording


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help=f"run folder holding {RRD_NAME} (or the .rrd file itself)")
    parser.add_argument("--web", action="store_true", help="serve the web viewer from here (port --port) instead of spawning one")
    parser.add_argument("--port", type=int, default=9090, help="web viewer port for --web")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def run(args: argparse.Namespace) -> dict:
    path = args.run_dir / RRD_NAME if args.run_dir.is_dir() else args.run_dir
    if not path.is_file():
        raise DataError(f"{path}: no Rerun recording (run the trial with `coiler run --rerun`)")
    entities = read_recording(path)
    ticks = max((len(t) for t in entities.values()), default=0)
    out = {"rerun_path": str(path), "ticks": ticks, "entities": len(entities), "opened": False, "how": ""}
    viewer = [sys.executable, "-m", "rerun"]
    if args.web:
        print(f"serving the Rerun web viewer on port {args.port} (Ctrl-C stops it)", file=sys.stderr, flush=True)
        subprocess.run([*viewer, "--web-viewer", "--web-viewer-port", str(args.port), str(path)], check=False)
        out.update(opened=True, how="web")
    elif os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        subprocess.Popen([*viewer, str(path)], start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.update(opened=True, how="viewer")
    else:
        out["how"] = (f"no display here: copy {path} and open it with `rerun {path.name}` (pip install rerun-sdk==0.41.0), "
                      f"or serve it from here with `coiler view {args.run_dir} --web` and browse port {args.port}")
        print(out["how"], file=sys.stderr)
    return out

"""Jobs for the `coiler.parallel.Runner` crash tests (module level, so spawned workers can import them by name)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path


def job(spec: tuple) -> int:
    """("ok", v) -> v * v; ("raise", v) -> ValueError; ("kill", v) -> SIGKILL of this process; ("sleep", s) -> 0 after s
    seconds; ("wait", path) -> write this process's pid to path, then sleep (for a kill from outside)."""
    kind, value = spec
    if kind == "ok":
        return value * value
    if kind == "raise":
        raise ValueError(f"job {value} fails on purpose")
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if kind == "sleep":
        time.sleep(value)
        return 0
    if kind == "wait":
        Path(value).write_text(str(os.getpid()))
        time.sleep(120)
        return -1
    raise AssertionError(kind)

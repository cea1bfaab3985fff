"""SIGINT and SIGTERM as exceptions, so that an interrupted run brakes the arm and writes its run folder on the way out.

SIGINT is Python's KeyboardInterrupt already (unless the process was started with SIGINT ignored, as a background job of a
non-interactive shell is: that choice is kept). SIGTERM (a service manager, `kill`, a batch scheduler) would end the
process without unwinding; `signals_as_exceptions` turns it into `Interrupted` for the duration of a command. The CLI
exits with 128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class Interrupted(BaseException):
    """A termination signal received while a command ran (a BaseException, like KeyboardInterrupt: `except Exception`
    clauses do not swallow it)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def interrupt_exit_code(err: BaseException) -> int | None:
    """The exit code for an interrupt (130 SIGINT, 143 SIGTERM), None if ``err`` is not one."""
    if isinstance(err, Interrupted):
        return err.exit_code
    if isinstance(err, KeyboardInterrupt):
        return 128 + signal.SIGINT
    return None


@contextmanager
def signals_as_exceptions() -> Iterator[None]:
    """Within the block SIGTERM raises `Interrupted` (main thread only; elsewhere the block runs unchanged)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        raise Interrupted(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

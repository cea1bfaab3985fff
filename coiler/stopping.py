"""When a trial ends before its time limit: the trial protocol (documented in docs/trials.md, "Protocols").

Two rules, chosen per suite (``stop:`` in configs/suites/*.yaml) or with ``coiler trials --stop``:

- ``hold`` (the default, and Table 2's): end once the tolerance has held for the task's ``hold_s`` and the error
  changed by less than 1 mm over that time. A trial that succeeds quickly ends just after, with an error just under
  the tolerance: its "task error" is where it crossed the tolerance, not where it converged.
- ``converged``: measure the converged error. A trial does not end when it first holds the tolerance; it runs on
  until its error has changed (max − min) by less than ``change_m`` over the last ``window_s``, or to its time limit.
  It ends early only once success is decided (the tolerance held for ``hold_s``): a trial that has not held it runs
  to its limit as under ``hold``, so a slowly improving trial is never cut off by the protocol.

The task error (mean over the trial's last second, `coiler.metrics.judge`) is then the converged error.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from pydantic import Field

from coiler.core.config import StrictModel

HOLD_SETTLED_M = 1e-3  # the hold rule: the error changed less than this over the hold time


class StopProtocol(StrictModel):
    """How a trial ends early: ``hold`` (tolerance held for hold_s) or ``converged`` (error steady over window_s)."""

    rule: Literal["hold", "converged"] = "hold"
    window_s: float = Field(default=2.0, gt=0.0, le=60.0, description="converged: the error's range over this window (s) ...")
    change_m: float = Field(default=5e-4, gt=0.0, le=0.05, description="... is below this (m)")

    @property
    def default(self) -> bool:
        """True for the hold rule (the protocol every trial had before protocols were named)."""
        return self.rule == "hold"

    def record(self) -> dict:
        """What a summary and a trial key record about the protocol (the hold rule has no parameters of its own)."""
        return {"rule": "hold"} if self.rule == "hold" else self.model_dump(mode="json")


HOLD = StopProtocol()
CONVERGED = StopProtocol(rule="converged")


class StopRule:
    """``stop_when(ticks)`` for the loop under a protocol; ``ended_s``: the tick time at which it ended the trial."""

    def __init__(self, protocol: StopProtocol, tolerance_m: float, hold_s: float, tick_hz: float) -> None:
        self.protocol = protocol
        self.tol = tolerance_m
        self.hold_ticks = int(round(hold_s * tick_hz))
        self.window_ticks = int(round(protocol.window_s * tick_hz))
        self.ended_s: float | None = None
        self._run = 0  # consecutive ticks within tolerance (ending with the latest)
        self._held = False  # the tolerance has held for hold_s (success is decided)
        self._check: Callable[[list], bool] = self._hold if protocol.rule == "hold" else self._converged

    def __call__(self, ticks: list) -> bool:
        e = ticks[-1].shape_error_m
        self._run = self._run + 1 if e is not None and e <= self.tol else 0
        self._held = self._held or self._run > self.hold_ticks
        done = self._check(ticks)
        if done:
            self.ended_s = float(ticks[-1].time_s)
        return done

    def _hold(self, ticks: list) -> bool:
        """Within tolerance over the last hold_s and settled (changed < 1 mm end to end)."""
        if self._run <= self.hold_ticks:
            return False
        tail = ticks[-self.hold_ticks - 1:]
        return abs(tail[-1].shape_error_m - tail[0].shape_error_m) < HOLD_SETTLED_M

    def _converged(self, ticks: list) -> bool:
        """Success decided and the error's range over the last window_s below change_m."""
        if not self._held or len(ticks) <= self.window_ticks:
            return False
        tail = [r.shape_error_m for r in ticks[-self.window_ticks - 1:]]
        if any(e is None for e in tail):
            return False
        return max(tail) - min(tail) < self.protocol.change_m

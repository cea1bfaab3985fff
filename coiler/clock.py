"""Tick clocks for the fixed-rate loop, with drift-free deadlines (deadline k = start + k·period, never 'now + period').

- `LockstepClock`: headless trials; the loop runs as fast as the machine allows and simulated time is the clock. A tick whose
  compute exceeds the period is still counted as an overrun (it would have missed its deadline on a real cell).
- `WallClock`: a real cell (`--realtime`); sleeps until each deadline. Overrun policy: a tick that ends after the next
  deadline is counted, the missed deadlines are skipped (no burst of catch-up ticks) and the loop re-aligns to the grid.
  On a simulated plant (``simulated_plant=True``, what `coiler run --realtime` drives) the time the simulator spends
  rendering the camera and stepping the physics — which the world does for free on a real cell, in parallel with the
  loop — is taken off the clock (`plant_time`): the deadline then judges the cell's own work (perceive, control, the
  motion generator, logging) against the period, whatever the simulator costs (the two-arm rig's two views alone
  render in ~58 ms of the 100 ms period).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class TickClock(Protocol):
    realtime: bool  # True: ticks are paced by the wall clock (a missed deadline is real)

    def start(self) -> None: ...
    def plant_time(self, seconds: float) -> None:
        """Time this tick spent in the plant (a simulator's rendering and physics), for a clock that discounts it."""
        ...
    def wait_next(self, compute_s: float) -> int:
        """Block until the next tick's deadline; return how many deadlines were missed (0 = on time)."""
        ...


class LockstepClock:
    """Simulated-time pacing: never waits; a tick is an overrun when its compute time exceeds the period."""

    realtime = False

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s

    def start(self) -> None:
        pass

    def plant_time(self, seconds: float) -> None:
        pass

    def wait_next(self, compute_s: float) -> int:
        return int(compute_s // self.period_s)


class WallClock:
    """Wall-clock pacing on a fixed grid of deadlines (monotonic clock); ``simulated_plant``: discount the plant's time."""

    realtime = True

    def __init__(self, period_s: float, now: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 simulated_plant: bool = False) -> None:
        self.period_s = period_s
        self._now = now
        self._sleep = sleep
        self.simulated_plant = simulated_plant
        self._t0 = 0.0
        self._k = 0

    def plant_time(self, seconds: float) -> None:
        """A simulated plant's time stands still for the cell: the deadline grid moves on by it."""
        if self.simulated_plant and seconds > 0:
            self._t0 += seconds

    def start(self) -> None:
        self._t0 = self._now()
        self._k = 0

    def wait_next(self, compute_s: float) -> int:
        self._k += 1
        now = self._now()
        deadline = self._t0 + self._k * self.period_s
        missed = 0
        if now > deadline:
            missed = int((now - deadline) // self.period_s) + 1
            self._k += missed
            deadline = self._t0 + self._k * self.period_s
        self._sleep(max(0.0, deadline - now))
        return missed

"""`FixedStepClock`: the simulated cells' time keeping — fixed-rate physics steps under a requested clock.

`advance(dt)` adds dt to the requested clock and runs every physics step whose end lies within it; the remainder
carries to the next call, so 10 Hz ticks, 500 Hz servo calls or odd dt all give the same trajectory. A cell using it
sets ``dt_s``, ``_requested_s``, ``_steps``, ``stats`` and ``_log_name`` and defines `_physics_step` and `_require_reset`.
"""

from __future__ import annotations

import logging
import math

log = logging.getLogger(__name__)


class FixedStepClock:
    """Mixin: `advance`, `time_s`, `physics_time_s` over the owner's fixed physics step."""

    dt_s: float
    _requested_s: float
    _steps: int
    stats: dict
    _log_name: str = "rig"

    def advance(self, dt_s: float) -> None:
        """Move simulated time forward by ``dt_s`` (s): run the physics steps that fit, keep the remainder."""
        self._require_reset()
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            self.stats["bad_advance"] = self.stats.get("bad_advance", 0) + 1
            log.warning("%s: advance(%r) ignored: dt must be finite and >= 0", self._log_name, dt_s)
            return
        self._requested_s += dt_s
        target_steps = int(math.floor(self._requested_s / self.dt_s + 1e-9))
        while self._steps < target_steps:
            self._physics_step()

    def time_s(self) -> float:
        """The rig clock (s): the sum of the `advance` calls since reset."""
        return self._requested_s

    def physics_time_s(self) -> float:
        """Time of the physics state (s): physics steps since reset × dt (≤ `time_s()`, by less than one step)."""
        return self._steps * self.dt_s

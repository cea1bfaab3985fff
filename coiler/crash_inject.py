"""Crash injection: a documented test hook that makes chosen trials raise or kill their own process at a seeded tick.

Set ``COILER_INJECT_CRASH`` to a JSON object (validated; a bad one is a one-line `ConfigError`)::

    {"seed": 7, "raise_rate": 0.05, "kill_trials": ["case1/fkm/3"]}

- ``raise_rate`` / ``kill_rate``: the probability that a trial raises `InjectedCrash` / SIGKILLs the process it runs in;
  ``raise_trials`` / ``kill_trials``: trials that always do (``TASK/CONTROLLER/SEED``, the controller as the batch's
  table names it, e.g. ``pignn+online``). A trial chosen for both is killed.
- the tick: ``tick`` if given, else drawn uniformly from the trial's planned ticks (duration × tick rate). A trial that
  ends earlier (success, a protective stop) never reaches it and is not hurt.
- the draws depend only on ``seed`` and the trial (task, controller, seed), never on the order or the process the
  trials run in, so `planned_fault` tells a test or bench in advance which trials will crash.

The hook acts in the trial's per-tick callback, after the tick is logged, so an injected exception takes the same path as a
real one (the loop brakes, the run folder gets its ticks and a summary saying "error: InjectedCrash: ..."), and an
injected kill is a real SIGKILL (in a batch's worker: the pool's dead-worker path; with ``--workers 1`` the batch
process itself dies, as it would by the out-of-memory killer). Production runs leave the variable unset.
"""

from __future__ import annotations

import json
import os
import signal
import zlib
from dataclasses import dataclass

import numpy as np
from pydantic import Field, field_validator

from coiler.core.config import StrictModel, UnitFloat, validate
from coiler.core.errors import ConfigError

ENV = "COILER_INJECT_CRASH"


class InjectedCrash(RuntimeError):
    """The exception an injected ``raise`` fault raises (a plain RuntimeError: a crash, not a user error)."""


class CrashInjectConfig(StrictModel):
    seed: int = Field(default=0, ge=0, lt=2**32)
    raise_rate: UnitFloat = 0.0
    kill_rate: UnitFloat = 0.0
    raise_trials: tuple[str, ...] = ()
    kill_trials: tuple[str, ...] = ()
    tick: int | None = Field(default=None, ge=0, description="the tick of every injected fault (None: drawn per trial)")

    @field_validator("raise_trials", "kill_trials")
    @classmethod
    def _trial_ids(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for t in v:
            parts = t.split("/")
            if len(parts) != 3 or not all(parts) or not parts[2].isdigit():
                raise ValueError(f"expected TASK/CONTROLLER/SEED (e.g. case1/fkm/3), got {t!r}")
        return v


@dataclass(frozen=True)
class Fault:
    """What the hook does to a trial: ``kind`` "raise" or "kill", after tick ``tick`` (0-based) is logged."""

    kind: str
    tick: int

    def fire(self, k: int) -> None:
        """Act if ``k`` is the fault's tick."""
        if k != self.tick:
            return
        if self.kind == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        raise InjectedCrash(f"injected crash at tick {k} ({ENV})")


def from_env(environ: dict | None = None) -> CrashInjectConfig | None:
    """The hook's config from ``$COILER_INJECT_CRASH`` (None when unset or empty)."""
    text = (os.environ if environ is None else environ).get(ENV, "").strip()
    if not text:
        return None
    try:
        doc = json.loads(text)
    except ValueError as err:
        raise ConfigError(f"${ENV}: not valid JSON ({err}); expected e.g. {{\"seed\": 7, \"raise_rate\": 0.05}}") from None
    return validate(CrashInjectConfig, doc, f"${ENV}")


def planned_fault(cfg: CrashInjectConfig | None, task: str, controller: str, seed: int, n_ticks: int) -> Fault | None:
    """The fault the hook injects into trial (task, controller, seed) of ``n_ticks`` planned ticks, or None."""
    if cfg is None or n_ticks < 1:
        return None
    trial = f"{task}/{controller}/{seed}"
    u_raise, u_kill, u_tick = np.random.default_rng([cfg.seed, zlib.crc32(f"{task}/{controller}".encode()), int(seed)]).random(3)
    if trial in cfg.kill_trials or u_kill < cfg.kill_rate:
        kind = "kill"
    elif trial in cfg.raise_trials or u_raise < cfg.raise_rate:
        kind = "raise"
    else:
        return None
    return Fault(kind, cfg.tick if cfg.tick is not None else int(u_tick * n_ticks))

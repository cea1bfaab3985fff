"""Trial suites: a named set of tasks and a seed count that together reproduce one of the paper's tables.

A suite file (``configs/suites/<name>.yaml`` or any path) lists task names, how many seeds (0..seeds-1) each runs and the trial protocol (``stop``, `coiler.stopping`);
`coiler trials --suite NAME` runs every listed controller on all of them and pools the trials per controller
(`pooled_table`), the paper's layout for Table 1 (100 trials per method over five targets).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator

from coiler.batch import aggregate
from coiler.core.config import StrictModel, load_named
from coiler.stopping import HOLD, StopProtocol


class SuiteConfig(StrictModel):
    """One suite: the tasks (names or paths) and the number of seeds per task."""

    name: str
    description: str = ""
    tasks: list[str] = Field(min_length=1, description="task names (configs/tasks) or paths")
    seeds: int = Field(ge=1, le=10000, description="seeds 0..seeds-1 per (task, controller)")
    stop: StopProtocol = Field(default=HOLD, description="when a trial ends early (coiler.stopping): hold or converged")

    @field_validator("tasks")
    @classmethod
    def _distinct(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError(f"tasks must be distinct, got {v}")
        return v


def load_suite(name_or_path: str) -> SuiteConfig:
    """The suite ``configs/suites/<name>.yaml`` (or a YAML path); unknown names or bad fields are a one-line error."""
    return load_named(SuiteConfig, "suites", name_or_path)


def pooled_table(trials: list[dict]) -> dict:
    """Per controller, the row over all its trials of every task (the Table 1 layout).

    Keys as `coiler.batch.aggregate` plus ``tick_compute_ms_p99`` and ``tick_decision_ms_p99``: the 99th percentile over
    the trials' own tick p99s (each trial records only its percentiles, not every tick); ``None`` where no trial has the
    key (records from before it existed).
    """
    by_ctrl: dict[str, list[dict]] = {}
    for t in trials:
        by_ctrl.setdefault(t["controller"], []).append(t)
    out = {}
    for ctrl, ss in by_ctrl.items():
        row = aggregate(ss)
        for key in ("tick_compute_ms_p99", "tick_decision_ms_p99"):
            p99s = [s[key] for s in ss if s.get(key) is not None]
            row[key] = float(np.percentile(p99s, 99)) if p99s else None
        row["tasks"] = sorted({s["task"] for s in ss})
        out[ctrl] = row
    return out

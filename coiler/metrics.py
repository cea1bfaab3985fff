"""Trial metrics (documented in docs/trials.md, "Metrics").

- shape error: mean Euclidean keypoint distance to the target (m; reported in cm), in the task's dimension (2D on the
  planar cell, 3D on the two-arm cell), on the rig's truth.
- E_p (paper eq 17): the sum over keypoints of the squared distance to the target (m²; reported in cm²). The paper calls
  it an "average error" but writes a sum of squares; we report it as written, beside the mean distance.
- success: shape error <= tolerance held continuously for ``hold_s`` before the time limit, with no overstretch and no
  protective stop.
- task time: the first time the shape error reaches the tolerance (s), None if never.
- task error: the mean shape error over the last second of the trial (m); ``task_e_p_cm2`` beside it: E_p's mean over
  the same second. Under the ``converged`` protocol (`coiler.stopping`) this is the converged error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def shape_error_m(positions_m: np.ndarray, target_m: np.ndarray) -> float:
    """Mean keypoint distance (m) between (N, d) positions and the (N, d) target (only the first d coordinates are used)."""
    d = target_m.shape[1]
    return float(np.mean(np.linalg.norm(positions_m[:, :d] - target_m, axis=1)))


def e_p_m2(positions_m: np.ndarray, target_m: np.ndarray) -> float:
    """Paper eq 17: sum of squared keypoint distances (m²)."""
    d = target_m.shape[1]
    return float(np.sum((positions_m[:, :d] - target_m) ** 2))


def tail_mean(times_s, values, window_s: float = 1.0) -> float:
    """Mean of per-tick ``values`` over the trial's last ``window_s`` (the task error's window; NaN without ticks)."""
    times_s = np.asarray(times_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if times_s.size == 0:
        return float("nan")
    tail = values[times_s >= times_s[-1] - window_s + 1e-9]
    return float(np.mean(tail)) if tail.size else float(values[-1])


@dataclass(frozen=True)
class TrialOutcome:
    """Success and timing derived from a trial's error trace."""

    success: bool
    task_time_s: float | None
    task_error_m: float
    reason: str


def judge(
    times_s: np.ndarray,
    errors_m: np.ndarray,
    tolerance_m: float,
    hold_s: float,
    time_limit_s: float,
    faulted: bool,
    fault_reason: str = "",
) -> TrialOutcome:
    """Apply the success rules to per-tick (time, shape error) samples; see the module docstring."""
    times_s = np.asarray(times_s, dtype=float)
    errors_m = np.asarray(errors_m, dtype=float)
    if times_s.size == 0:
        return TrialOutcome(False, None, float("nan"), "no ticks")
    task_error = tail_mean(times_s, errors_m)
    within = (errors_m <= tolerance_m) & np.isfinite(errors_m)
    reached = np.flatnonzero(within)
    task_time = float(times_s[reached[0]]) if reached.size else None
    held = False
    start = None
    for t, ok in zip(times_s, within):
        if t > time_limit_s + 1e-9:
            break
        if ok:
            start = t if start is None else start
            if t - start >= hold_s - 1e-9:
                held = True
                break
        else:
            start = None
    if faulted:
        return TrialOutcome(False, task_time, task_error, fault_reason or "fault")
    if not held:
        return TrialOutcome(False, task_time, task_error, "tolerance not reached and held before the time limit")
    return TrialOutcome(True, task_time, task_error, "ok")

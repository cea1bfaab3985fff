"""Closed-loop regression and determinism: a short seeded headless trial against a stored trace.

The trace (tests/data/closed_loop_trace.json) was written by ``python tests/test_closed_loop.py --record``; the failure
message prints the largest difference. Same seed, same result: two runs in one process agree exactly.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial

TRACE = Path(__file__).parent / "data" / "closed_loop_trace.json"
CASES = [("case1", "online_learning", 3, 2.0)]


def _trace(runs: Path, task: str, controller: str, seed: int, duration: float) -> dict:
    s = run_trial(load_task(task), TrialOptions(controller=controller, seed=seed, duration_s=duration, runs_root=runs))
    ticks = [json.loads(line) for line in (Path(s["run_dir"]) / "ticks.jsonl").read_text().splitlines()]
    return {
        "truth_keypoints_m": [t["truth_keypoints_m"] for t in ticks],
        "twist": [t["twist"] for t in ticks],
        "controller_status": [t["controller_status"] for t in ticks],
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


@pytest.mark.parametrize("task, controller, seed, duration", CASES)
def test_same_seed_same_result_and_matches_stored_trace(runs, task, controller, seed, duration):
    a = _trace(runs, task, controller, seed, duration)
    b = _trace(runs, task, controller, seed, duration)
    assert a == b, "two runs with the same seed differ"
    stored = json.loads(TRACE.read_text())[f"{task}/{controller}/{seed}"]
    assert a["controller_status"] == stored["controller_status"]
    for key in ("truth_keypoints_m", "twist"):
        diff = np.max(np.abs(np.asarray(a[key], float) - np.asarray(stored[key], float)))
        assert diff < 1e-6, f"{key}: max difference to the stored trace {diff:.3g} (re-record only for an intended change)"


def test_other_seed_other_result(runs):
    a = _trace(runs, "case1", "online_learning", 3, 0.5)
    b = _trace(runs, "case1", "online_learning", 4, 0.5)
    assert a["truth_keypoints_m"] != b["truth_keypoints_m"]


if __name__ == "__main__" and "--record" in sys.argv:
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task, controller, seed, duration in CASES:
            out[f"{task}/{controller}/{seed}"] = _trace(Path(tmp), task, controller, seed, duration)
    TRACE.write_text(json.dumps(out))
    print(f"wrote {TRACE}")

"""Faults during a real trial get a logged safe reaction and the run folder is still written."""

import json
from pathlib import Path

import numpy as np

from coiler.core.types import Keypoints, SensorStatus
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def _run(tmp_path, duration=1.5):
    return run_trial(load_task("case1"), TrialOptions(controller="pignn", seed=0, duration_s=duration, runs_root=tmp_path))


def test_lost_markers_stop_the_arm_and_end_the_trial(tmp_path, monkeypatch):
    from perception.sensor import MarkerSensor

    real_step = MarkerSensor.step
    calls = {"n": 0}

    def flaky(self, frame, gripper_xy_m=None):
        calls["n"] += 1
        if calls["n"] > 3:
            return Keypoints(np.full((13, 2), np.nan), np.zeros(13), SensorStatus.LOST, frame.timestamp_s)
        return real_step(self, frame, gripper_xy_m)

    monkeypatch.setattr(MarkerSensor, "step", flaky)
    s = _run(tmp_path, duration=5.0)
    assert not s["success"] and "sensor lost" in s["reason"]
    folder = Path(s["run_dir"])
    ticks = [json.loads(line) for line in (folder / "ticks.jsonl").read_text().splitlines()]
    lost = [t for t in ticks if "sensor_lost" in t["events"]]
    assert lost and all(np.allclose(t["twist"], 0.0) for t in lost)
    assert (folder / "summary.json").is_file() and (folder / "shape.png").is_file()


def test_nan_prediction_gives_safe_twist(tmp_path, monkeypatch):
    from coiler.predictor.export import TorchScriptPredictor

    def nan_jacobian(self, history, control):
        return np.full((13, 2), np.nan), np.full((26, 3), np.nan)

    monkeypatch.setattr(TorchScriptPredictor, "jacobian", nan_jacobian)
    s = _run(tmp_path)
    assert s["status_counts"].get("controller:model_nan", 0) == s["ticks"]
    ticks = [json.loads(line) for line in (Path(s["run_dir"]) / "ticks.jsonl").read_text().splitlines()]
    assert all(np.allclose(t["twist"], 0.0) for t in ticks)  # from rest, the safe twist stays zero

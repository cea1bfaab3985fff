"""examples/custom_controller.py: a controller written outside coiler, on the shipped .pt alone, runs in coiler's loop
(seeded case1 trial, the same rig, sensor and motion as `coiler run`) and reduces the shape error."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from coiler.core.interfaces import Controller

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "coiler" / "models" / "pignn_fiber_0p6.pt"


PLUGIN = "examples.custom_controller:make"


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """A seeded 10 s case1 trial of the example controller, plugged in by import path as `coiler run --controller` does."""
    from coiler.controller_registry import ControllerContext, build
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, load_mpc_config, run_trial

    old = os.getcwd()
    os.chdir(ROOT)  # the plug-in path is resolved from the current directory, like `python -m`
    try:
        task = load_task("case1")
        controller = build(PLUGIN, ControllerContext(task, 3, load_mpc_config(False))).controller
        summary = run_trial(task, TrialOptions(controller=PLUGIN, seed=0, duration_s=10.0, runs_root=tmp_path_factory.mktemp("runs")))
    finally:
        os.chdir(old)
    ticks = [json.loads(line) for line in (Path(summary["run_dir"]) / "ticks.jsonl").read_text().splitlines()]
    return controller, summary, ticks


def test_example_satisfies_the_controller_protocol(trial):
    controller, _, _ = trial
    assert isinstance(controller, Controller)
    assert controller.history_len == 3  # m + 1 from the model's metadata


def test_example_controller_reduces_the_shape_error(trial):
    _, summary, ticks = trial
    assert summary["controller"] == PLUGIN
    assert {t["controller_status"] for t in ticks} == {"ok"}
    errors = np.array([t["shape_error_m"] for t in ticks])
    print(f"shape error {errors[0] * 100:.2f} cm -> {errors[-1] * 100:.2f} cm, min {errors.min() * 100:.2f} cm")
    # measured: 9.05 -> 0.38 cm (seeds 1, 2: 9.39 -> 0.41, 10.07 -> 0.49 cm); the task's tolerance is 1 cm
    assert errors[0] > 0.05
    assert errors[-1] < 0.01 and errors[-1] < 0.1 * errors[0]

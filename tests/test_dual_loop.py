"""The dual loop on the two-arm cell, end to end: short trials (1–2 s of rig time) of `coiler run` on table1_a with the
model-free controllers, the run folder, determinism, the seeded start, faults, interrupts and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from coiler.cli import main
from coiler.core.types import Keypoints, SensorStatus
from coiler.predictor.export import MODELS_DIR
from coiler.predictor.manifest import write_manifest
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def _ticks(run_dir) -> list[dict]:
    return [json.loads(line) for line in (Path(run_dir) / "ticks.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """`coiler run --task table1_a --controller online_learning --duration 1.5 --video --json` (in process)."""
    import contextlib
    import io

    runs = tmp_path_factory.mktemp("runs")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["run", "--task", "table1_a", "--controller", "online_learning", "--duration", "1.5", "--video",
                     "--runs", str(runs), "--json"])
    return code, json.loads(out.getvalue().strip().splitlines()[-1])


def test_run_on_the_dual_cell_writes_the_run_folder(cli_run):
    code, js = cli_run
    assert code == 1 and js["success"] is False  # 1.5 s of probing cannot reach the target: a failed trial, exit 1
    assert (js["cell"], js["dimension"], js["n_u"]) == ("dual", 3, 12)
    folder = Path(js["run_dir"])
    for name in ("summary.json", "ticks.jsonl", "shape.png", "error.png", "twist.png", "video.mp4"):
        assert (folder / name).stat().st_size > 0, name
    summary = json.loads((folder / "summary.json").read_text())
    assert (summary["cell"], summary["dimension"], summary["n_u"], summary["stop"]) == ("dual", 3, 12, None)
    assert summary["fiber"] == "fiber_untrained_3d" and summary["drawn"]["randomized"] is True
    ticks = _ticks(folder)
    assert len(ticks) == 15 == summary["ticks"]
    target = load_task("table1_a").config.target
    for t in ticks:
        assert np.shape(t["keypoints_m"]) == (13, 3) and np.shape(t["truth_keypoints_m"]) == (13, 3)
        assert np.shape(t["twist"]) == (12,) and np.shape(t["gripper_position_m"]) == (2, 3)
        assert np.shape(t["joint_command_positions_rad"]) == (2, 6)
        # shape error: the mean 3D keypoint distance on the rig's truth
        assert t["shape_error_m"] == pytest.approx(np.mean(np.linalg.norm(np.asarray(t["truth_keypoints_m"]) - target, axis=1)))
        assert t["controller_status"] == "probing"
    # the sensor sees the hanging fiber: perceived keypoints within 1 cm of the truth (median over the trial)
    err = [np.median(np.linalg.norm(np.asarray(t["keypoints_m"]) - t["truth_keypoints_m"], axis=1)) for t in ticks]
    assert np.median(err) < 0.01
    # the grippers hold the fiber's ends: the end keypoints (truth) at the TCPs (kinematics)
    last = ticks[-1]
    assert np.linalg.norm(np.asarray(last["truth_keypoints_m"])[[0, -1]] - last["gripper_position_m"], axis=1).max() < 0.005
    # probing moves the arms: some twist component non-zero
    assert max(np.abs(t["twist"]).max() for t in ticks) > 0.0


def test_pure_physical_reduces_the_shape_error(tmp_path):
    s = run_trial(load_task("table1_a"), TrialOptions(controller="pure_physical", seed=0, duration_s=1.5, runs_root=tmp_path))
    assert (s["cell"], s["n_u"]) == ("dual", 12)
    errors = [t["shape_error_m"] for t in _ticks(s["run_dir"])]
    assert errors[-1] < 0.5 * errors[0]  # from the hanging start towards the target, on the rig's truth


def test_same_seed_same_trial_other_seed_other_start(tmp_path, cli_run):
    task = load_task("table1_a")
    a = run_trial(task, TrialOptions(controller="online_learning", seed=0, duration_s=1.0, runs_root=tmp_path / "a"))
    ref = _ticks(cli_run[1]["run_dir"])[:10]
    got = _ticks(a["run_dir"])
    assert [t["truth_keypoints_m"] for t in got] == [t["truth_keypoints_m"] for t in ref]
    b = run_trial(task, TrialOptions(controller="online_learning", seed=3, duration_s=0.2, runs_root=tmp_path / "b"))
    jit = task.config.initial
    for s in (a, b):
        off = np.asarray(s["drawn"]["grip_offsets_m"])
        assert off.shape == (2, 3) and np.abs(off).max() <= jit.position_jitter_m
        assert max(s["drawn"]["tool_rotation_angles_rad"]) <= jit.orientation_jitter_rad
    assert a["drawn"]["grip_offsets_m"] != b["drawn"]["grip_offsets_m"]
    assert a["drawn"]["friction"] != b["drawn"]["friction"]
    # the grippers start where the jitter put them (kinematics): the reset grip points + the seed's offsets
    start = np.asarray(b["initial_grippers_m"])
    reset = np.array([[-0.2, 0.3, 0.4], [0.2, 0.3, 0.4]])
    assert np.abs(start - reset - np.asarray(b["drawn"]["grip_offsets_m"])).max() < 2e-3


class LostSensor:
    """A multi-view sensor whose cameras see nothing from the first tick on."""

    def reset(self) -> None:
        pass

    def step(self, frames, gripper_positions_m=None):
        return Keypoints(np.full((13, 3), np.nan), np.zeros(13), SensorStatus.LOST, frames[0].timestamp_s)


class PullApart:
    """A controller that drives the grippers apart along x at 6 cm/s each (it overstretches the fiber)."""

    history_len = 1

    def reset(self, target) -> None:
        pass

    def step(self, obs):
        from coiler.core.types import ControlDecision

        u = np.zeros(12)
        u[0], u[6] = -0.06, 0.06
        return ControlDecision(u, "ok", {})


def _faulty(tmp_path, wrap, duration=2.0):
    return run_trial(load_task("table1_a"), TrialOptions(controller="online_learning", seed=0, duration_s=duration,
                                                          runs_root=tmp_path, wrap=wrap))


def test_lost_sensor_is_a_fault_stop_with_the_arms_still(tmp_path):
    s = _faulty(tmp_path, lambda rig, sensor, ctrl, seed: (rig, LostSensor(), ctrl))
    assert not s["success"] and s["stop"]["kind"] == "fault" and s["stop"]["rule"] == "sensor_lost"
    assert s["stop"]["tick"] == 9 and s["stop"]["at_rest"]
    ticks = _ticks(s["run_dir"])
    assert all(np.allclose(t["twist"], 0.0) and "sensor_lost" in t["events"] for t in ticks)


def test_pulling_the_grippers_apart_is_an_overstretch_stop(tmp_path):
    s = _faulty(tmp_path, lambda rig, sensor, ctrl, seed: (rig, sensor, PullApart()), duration=3.0)
    assert s["stop"]["kind"] == "protective" and s["stop"]["rule"] == "overstretch", s["stop"]
    last = _ticks(s["run_dir"])[-1]
    g = np.asarray(last["gripper_position_m"])
    assert np.linalg.norm(g[1] - g[0]) > 0.98 * 0.6 and s["stop"]["at_rest"]
    assert "gripper_slip" not in s["stop"]["rule"]  # the kinematic stop comes before the fiber slips


def test_interrupt_brakes_and_writes_the_summary(tmp_path):
    def progress(rec):
        if rec.k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trial(load_task("table1_a"), TrialOptions(controller="online_learning", seed=0, duration_s=2.0,
                                                       runs_root=tmp_path, progress=progress))
    (folder,) = list(tmp_path.iterdir())
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reason"] == "interrupted" and summary["cell"] == "dual"
    assert len(_ticks(folder)) == 4


@pytest.mark.parametrize("argv, fragment", [
    (["run", "--task", "table1_a", "--controller", "pignn", "--models", "{planar_only}"], "dual_two_arm"),
    (["run", "--task", "table1_a", "--rerun"], "--rerun"),
    (["run", "--task", "case1", "--cell", "dual"], "for the planar cell"),
])
def test_bad_input_on_the_dual_cell_is_one_line(tmp_path, capsys, argv, fragment):
    planar_only = tmp_path / "planar_models"  # a models folder with a planar model only: nothing fits a dual task
    planar_only.mkdir()
    shutil.copy(MODELS_DIR / "pignn_fiber_0p6.pt", planar_only / "pignn_0p6.pt")
    write_manifest(planar_only)
    runs = tmp_path / "runs"
    argv = [a.format(planar_only=planar_only) for a in argv]
    assert main(argv + ["--runs", str(runs), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert not runs.exists() or not any(runs.iterdir())

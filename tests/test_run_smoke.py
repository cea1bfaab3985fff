"""`coiler run` end to end for a few simulated seconds: the JSON contract, the run folder, and the exit codes
(0 the trial succeeded, 1 it did not, 2 bad input)."""

import json
import subprocess
import sys

import pytest

from coiler.cli import main

RUN_KEYS = {"success", "task_error_cm", "task_time_s", "tick_compute_ms_p50", "tick_compute_ms_p99", "tick_decision_ms_p99",
            "overruns", "run_dir"}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    proc = subprocess.run(
        [sys.executable, "-m", "coiler.cli", "run", "--task", "case1", "--duration", "1.5", "--video", "--runs", str(runs), "--json"],
        capture_output=True, text=True, timeout=600,
    )
    return proc, runs


def test_run_prints_one_json_object_last_and_writes_the_folder(smoke_run):
    proc, runs = smoke_run
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert RUN_KEYS <= set(out)
    # 1.5 s is too short to reach and hold the tolerance: the trial fails, and the exit code says so.
    assert out["success"] is False and proc.returncode == 1, proc.stderr[-2000:]
    run_dir = out["run_dir"]
    import pathlib

    folder = pathlib.Path(run_dir)
    for name in ("summary.json", "ticks.jsonl", "shape.png", "error.png", "twist.png", "video.mp4"):
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0, name
    ticks = [json.loads(line) for line in (folder / "ticks.jsonl").read_text().splitlines()]
    assert len(ticks) == 15
    assert {"time_s", "keypoints_m", "confidence", "twist", "joint_command_positions_rad", "timings_ms", "sensor_status",
            "controller_status", "shape_error_m"} <= set(ticks[0])
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["controller"] == "pignn" and summary["ticks"] == 15


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["run", "--task", "no_such_task"], "unknown task 'no_such_task'"),
        (["run", "--task", "case1", "--controller", "magic"], "unknown controller 'magic'"),
    ],
)
def test_bad_names_exit_2_with_one_line(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1


def test_bad_task_name_exits_2_with_one_line_on_stderr_in_a_subprocess():
    proc = subprocess.run([sys.executable, "-m", "coiler.cli", "run", "--task", "no_such_task", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "unknown task 'no_such_task'" in proc.stderr


@pytest.mark.parametrize("success, code", [(True, 0), (False, 1)])
def test_run_exit_code_follows_the_trial(monkeypatch, capsys, success, code):
    import coiler.commands.run as run_cmd

    summary = {"success": success, "reason": "ok" if success else "tolerance not reached", "task_error_cm": 0.3,
               "task_time_s": 5.0 if success else None, "tick_compute_ms_p50": 1.0, "tick_compute_ms_p99": 2.0,
               "tick_decision_ms_p99": 1.5, "overruns": 0, "run_dir": "runs/x", "final_shape_error_cm": 0.3, "wall_time_s": 1.0, "sim_time_s": 3.0}
    monkeypatch.setattr(run_cmd, "run_trial", lambda task, opts: summary)
    assert main(["run", "--task", "case1", "--json"]) == code
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["success"] is success
    assert (out["cell"], out["dimension"], out["n_u"]) == ("planar", 2, 3)  # the planar cell says so too


def test_task_with_wrong_target_shape_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nfiber: fiber_0p6\ntarget_m: [[0.0, 0.0]]\n")
    assert main(["run", "--task", str(bad)]) == 2
    assert "has 1 keypoints" in capsys.readouterr().err


def test_model_for_another_fiber_exits_2(capsys):
    from coiler.predictor import default_model_path

    assert main(["run", "--task", "case4", "--model", str(default_model_path("fiber_0p6"))]) == 2
    err = capsys.readouterr().err
    assert "trained on a 0.60 m fiber" in err and "fiber_1p0" in err

"""The run folder is always there and true: ticks streamed, summary atomic, written on exceptions, SIGINT and SIGTERM."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coiler.run_folder import write_atomic
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial

CHILD = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "  # a background job starts with SIGINT ignored
         "from coiler.cli import main; sys.exit(main(sys.argv[1:]))")


def _ticks(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "ticks.jsonl").read_text().splitlines()]


def test_write_atomic_replaces_whole_and_leaves_no_temp(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")
    write_atomic(path, '{"a": 1}\n')
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_run_exits_130_143_with_summary_and_ticks(tmp_path, sig, code):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "run", "--task", "case1", "--duration", "30", "--runs", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            logs = list(tmp_path.glob("*_case1_pignn_s0/ticks.jsonl"))
            if logs and len(logs[0].read_text().splitlines()) >= 3:
                break
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            time.sleep(0.1)
        else:
            pytest.fail("the run wrote no ticks in 300 s")
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == code, err[-2000:]
    assert "Traceback" not in err and "interrupted" in err.splitlines()[-1]
    folder = logs[0].parent
    summary = json.loads((folder / "summary.json").read_text())
    ticks = _ticks(folder)
    assert summary["reason"] == "interrupted" and summary["success"] is False
    assert len(ticks) >= 3 and summary["ticks"] >= len(ticks) - 1 and [t["k"] for t in ticks] == list(range(len(ticks)))


def _run(tmp_path, duration=1.0, **kw):
    return run_trial(load_task("case1"), TrialOptions(controller="pignn", seed=0, duration_s=duration, runs_root=tmp_path, **kw))


def test_exception_during_the_run_still_writes_a_true_summary(tmp_path):
    def progress(rec):
        if rec.k == 4:
            raise RuntimeError("display died")

    with pytest.raises(RuntimeError):
        _run(tmp_path, progress=progress)
    (folder,) = [p for p in tmp_path.iterdir() if p.name.endswith("_s0")]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reason"] == "error: RuntimeError: display died" and not summary["success"]
    assert len(_ticks(folder)) == 5


def test_reason_names_the_faults_that_spoiled_a_run(tmp_path, monkeypatch):
    from coiler.predictor.export import TorchScriptPredictor

    real = TorchScriptPredictor.jacobian
    tick = {"k": 0}  # the tick being computed (the progress callback runs at each tick's end)

    def burst(self, history, control):  # NaN in ticks 2-4: below the fault-stop count, the run goes on
        if 2 <= tick["k"] <= 4:
            return np.full((13, 2), np.nan), np.full((26, 3), np.nan)
        return real(self, history, control)

    monkeypatch.setattr(TorchScriptPredictor, "jacobian", burst)
    s = _run(tmp_path, duration=1.0, progress=lambda rec: tick.__setitem__("k", rec.k + 1))
    assert s["stop"] is None and s["fault_ticks"]["model_fault"] == 3
    assert s["reason"].startswith("tolerance not reached") and "model fault in 3 ticks" in s["reason"]


def test_model_nan_for_k_ticks_stops_the_trial_and_says_so(tmp_path, monkeypatch):
    from coiler.predictor.export import TorchScriptPredictor

    monkeypatch.setattr(TorchScriptPredictor, "jacobian", lambda self, h, c: (np.full((13, 2), np.nan), np.full((26, 3), np.nan)))
    s = _run(tmp_path, duration=5.0)
    assert s["ticks"] == 5 and s["stop"]["rule"] == "model_fault" and s["stop"]["kind"] == "fault"
    assert "model fault for 5 consecutive ticks (model_nan)" == s["reason"] and s["stop"]["at_rest"]

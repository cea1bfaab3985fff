"""A crash is a row, not the end of a batch (issue 26).

The pool (`coiler.parallel.Runner`) on tiny jobs: a job that raises or whose worker is killed by a real SIGKILL (its own,
or one sent from outside) is a `JobCrash` in its place; every other job returns, and the dead worker is replaced.
Real batches (`coiler trials`, case1, fkm, 0.5 s trials) with the documented crash-injection hook
(``$COILER_INJECT_CRASH``, `coiler.crash_inject`): the crashed trials are failed rows named in the table, their run
folders hold the traceback, every other trial's figures are those of a clean run, the exit code is 1, a rerun keeps the
crashed rows and ``--retry-crashed`` runs them again.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from crash_jobs import job

from coiler.batch import TRACEBACK_NAME
from coiler.cli import main
from coiler.crash_inject import InjectedCrash, from_env, planned_fault
from coiler.parallel import JobCrash, JobCrashed, Runner
from coiler.report import to_json
from coiler.result_store import ResultStore, figures

INJECT = "COILER_INJECT_CRASH"


# ----------------------------------------------------------------------------------------------------- the pool
def test_a_raising_job_and_a_killed_worker_are_crashes_and_the_rest_return():
    jobs = [("ok", 1), ("raise", 2), ("ok", 3), ("kill", 4), ("ok", 5), ("ok", 6), ("ok", 7)]
    with Runner(2) as runner:
        got = dict(runner.run(job, jobs, keep_going=True))
        replaced = runner.workers_replaced
    assert sorted(got) == list(range(len(jobs)))  # every job once: none lost, none twice
    assert {i: got[i] for i in (0, 2, 4, 5, 6)} == {0: 1, 2: 9, 4: 25, 5: 36, 6: 49}
    raised, killed = got[1], got[3]
    assert isinstance(raised, JobCrash) and raised.kind == "exception" and raised.error_type == "ValueError"
    assert raised.message == "ValueError: job 2 fails on purpose" and "Traceback" in raised.traceback
    assert isinstance(killed, JobCrash) and killed.kind == "worker_died" and killed.exit_signal == "SIGKILL"
    assert "SIGKILL" in killed.message and replaced == 1


def test_a_worker_killed_from_outside_is_the_crash_of_its_one_job(tmp_path):
    pid_file = tmp_path / "pid"

    def kill_when_started():
        for _ in range(1200):
            if pid_file.is_file() and pid_file.read_text():
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_when_started, daemon=True)
    killer.start()
    with Runner(2) as runner:
        got = dict(runner.run(job, [("wait", str(pid_file)), ("sleep", 1.0), ("ok", 4)], keep_going=True))
    killer.join(timeout=5)
    assert got[1] == 0 and got[2] == 16  # the job in flight on the other worker finished undisturbed
    assert isinstance(got[0], JobCrash) and got[0].exit_signal == "SIGKILL" and got[0].pid == int(pid_file.read_text())


def test_without_keep_going_a_crash_is_raised():
    with pytest.raises(ValueError, match="job 2 fails"), Runner(2) as runner:
        list(runner.run(job, [("ok", 1), ("raise", 2)]))
    with pytest.raises(JobCrashed, match="SIGKILL"), Runner(2) as runner:
        list(runner.run(job, [("kill", 1), ("ok", 2)]))
    with pytest.raises(ValueError, match="job 2 fails"), Runner(1) as runner:  # in this process, the same
        list(runner.run(job, [("raise", 2)]))
    with Runner(1) as runner:
        got = dict(runner.run(job, [("raise", 2), ("ok", 3)], keep_going=True))
    assert isinstance(got[0], JobCrash) and got[0].error_type == "ValueError" and got[1] == 9


# ------------------------------------------------------------------------------------------------ the hook
def test_the_injection_hook_is_validated_and_seeded_per_trial():
    assert from_env({}) is None and from_env({INJECT: " "}) is None
    for bad in ("{", '{"raise_rate": 2}', '{"kill_trials": ["case1/fkm"]}', '{"what": 1}', "[1]"):
        with pytest.raises(Exception, match=INJECT):
            from_env({INJECT: bad})
    cfg = from_env({INJECT: '{"seed": 3, "raise_rate": 0.25, "kill_trials": ["case1/fkm/7"]}'})
    faults = {s: planned_fault(cfg, "case1", "fkm", s, 40) for s in range(400)}
    assert faults[7].kind == "kill"
    raised = [s for s, f in faults.items() if f is not None and f.kind == "raise"]
    assert 60 < len(raised) < 140 and all(0 <= faults[s].tick < 40 for s in raised)
    again = {s: planned_fault(cfg, "case1", "fkm", s, 40) for s in reversed(range(400))}
    assert again == faults  # a trial's fault depends on the trial, not on the order
    with pytest.raises(InjectedCrash, match="tick 5"):
        planned_fault(from_env({INJECT: '{"raise_trials": ["a/b/1"], "tick": 5}'}), "a", "b", 1, 10).fire(5)


def test_a_bad_injection_spec_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(INJECT, '{"raise_rate": -1}')
    assert main(["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"${INJECT}: field 'raise_rate'" in err[0], err
    assert not (tmp_path / "b" / "records").exists()


# ------------------------------------------------------------------------------------------------ real batches
GRID = ["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", "4", "--duration", "0.5", "--no-progress", "--json"]


def _trials(argv, monkeypatch, capsys, inject: dict | None) -> tuple[int, dict]:
    if inject is None:
        monkeypatch.delenv(INJECT, raising=False)
    else:
        monkeypatch.setenv(INJECT, json.dumps(inject))
    rc = main(argv)
    out = capsys.readouterr().out.strip().splitlines()
    return rc, json.loads(out[-1])


def _records(folder) -> dict:
    store = ResultStore(folder)
    return {store.read(k)["seed"]: store.read(k) for k in store.keys()}


def test_crashes_are_rows_the_others_are_untouched_and_the_exit_code_is_1(tmp_path, monkeypatch, capsys):
    serial, pooled = tmp_path / "serial", tmp_path / "pooled"
    # in this process (--workers 1): seed 1 raises at tick 2
    rc, res = _trials([*GRID, "--workers", "1", "--out", str(serial)], monkeypatch, capsys,
                      {"raise_trials": ["case1/fkm/1"], "tick": 2})
    assert rc == 1 and res["trials_run"] == 4 and res["trials_crashed"] == 1
    assert [(c["seed"], c["reason"]) for c in res["crashes"]] == [(1, "crashed: InjectedCrash: injected crash at tick 2 "
                                                                       f"({INJECT})")]
    row = res["table"]["case1"]["fkm"]
    assert row["trials"] == 4 and row["crashes"] == 1 and row["crashed_seeds"] == [1] and row["successes"] == 0
    rec = _records(serial)[1]
    assert rec["crashed"] and rec["success"] is False and rec["task_error_cm"] is None
    folder = serial / "runs" / "case1_fkm_s1"
    assert rec["run_dir"] == str(folder.resolve())
    tb = (folder / TRACEBACK_NAME).read_text()
    assert tb.startswith("Traceback") and "InjectedCrash: injected crash at tick 2" in tb
    summary = json.loads((folder / "summary.json").read_text())  # the trial's own summary, ended by the exception
    assert summary["reason"].startswith("error: InjectedCrash") and summary["ticks"] == 3
    assert "case1 fkm seed 1: crashed: InjectedCrash" in (serial / "table.md").read_text()
    # a rerun keeps the crashed row (a crash is a finished, failed trial) and still exits 1
    rc, res = _trials([*GRID, "--workers", "1", "--out", str(serial)], monkeypatch, capsys, None)
    assert rc == 1 and res["trials_run"] == 0 and res["trials_crashed"] == 1
    # --retry-crashed runs it again: now the batch is clean
    rc, res = _trials([*GRID, "--workers", "1", "--out", str(serial), "--retry-crashed"], monkeypatch, capsys, None)
    assert rc == 0 and res["trials_run"] == 1 and res["trials_reused"] == 3 and res["trials_crashed"] == 0
    assert (serial / "runs" / "case1_fkm_s1_2" / "summary.json").is_file()  # the retry's own folder
    clean = _records(serial)
    assert not any(s.get("crashed") for s in clean.values())

    # two workers: seed 2 raises, seed 3's worker is SIGKILLed at tick 2 (a real signal); seeds 0 and 1 run beside them
    inject = {"raise_trials": ["case1/fkm/2"], "kill_trials": ["case1/fkm/3"], "tick": 2}
    rc, res = _trials([*GRID, "--workers", "2", "--out", str(pooled)], monkeypatch, capsys, inject)
    assert rc == 1 and res["trials_run"] == 4 and res["trials_crashed"] == 2
    cfg = from_env({INJECT: json.dumps(inject)})
    predicted = {s: planned_fault(cfg, "case1", "fkm", s, 5) for s in range(4)}
    crashed = {c["seed"]: c["reason"] for c in res["crashes"]}
    assert set(crashed) == {s for s, f in predicted.items() if f is not None} == {2, 3}
    assert crashed[2].startswith("crashed: InjectedCrash") and crashed[3].startswith("crashed: worker process killed by SIGKILL")
    recs = _records(pooled)
    for seed in (0, 1):  # every other trial: the figures of the clean run, byte for byte
        assert not recs[seed].get("crashed")
        assert to_json(figures(recs[seed])) == to_json(figures(clean[seed])), seed
    killed = pooled / "runs" / "case1_fkm_s3"
    assert "SIGKILL" in (killed / TRACEBACK_NAME).read_text()
    assert json.loads((killed / "summary.json").read_text())["reason"].startswith("crashed: worker process killed")
    assert len((killed / "ticks.jsonl").read_text().splitlines()) == 3  # the ticks it logged before it died
    assert recs[3]["crash"]["exit_signal"] == "SIGKILL" and recs[2]["crash"]["error_type"] == "InjectedCrash"
    md = (pooled / "table.md").read_text()
    assert "Crashed trials (2;" in md and "case1 fkm seed 2: crashed" in md and "case1 fkm seed 3: crashed" in md
    assert main(["report", str(pooled), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["trials_crashed"] == 2


STOP_SCRIPT = """
import sys
from crash_jobs import job
from coiler.interrupts import signals_as_exceptions
from coiler.parallel import Runner
with signals_as_exceptions(), Runner(2) as runner:
    for i, value in runner.run(job, [("wait", sys.argv[1]), ("sleep", 60)], keep_going=True):
        print("yielded", i, type(value).__name__, flush=True)
"""


def test_a_stop_of_the_whole_process_group_is_an_interrupt_not_a_crash(tmp_path):
    """SIGTERM to the process group (a scheduler stopping the job) ends the run as an interrupt: the worker that the
    same signal ended is not yielded as a crash (its job would otherwise count as finished on resume)."""
    pid_file = tmp_path / "pid"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", STOP_SCRIPT, str(pid_file)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        for _ in range(1200):
            if pid_file.is_file() and pid_file.read_text() or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert "yielded" not in out and "Interrupted: interrupted by SIGTERM" in err, (out, err)

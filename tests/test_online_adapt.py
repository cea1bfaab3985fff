"""`coiler run --adapt online` (coiler.online_adapt): the update jobs learn, a seed fixes them, bad updates are rejected,
bad requests are one-line errors.

Transitions of "another fiber" come from the synthetic planar rod (`coiler.predictor.synthetic`) with the values of
configs/fibers/fiber_0p6_stiff.yaml (E × 2, μ 0.5; and another simulator than the rig the shipped model was trained on),
fed to the adapting source as the loop would: one `Observation` per tick, the previous tick's twist as ``previous_twist``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from coiler.cli import main
from coiler.core.config import config_root, load_named
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig
from coiler.core.types import Keypoints, Observation, SensorStatus
from coiler.online_adapt import OnlineAdaptConfig, build_source, load_config
from coiler.predictor import load_predictor

MODEL = config_root().parent / "coiler" / "models" / "pignn_fiber_0p6.pt"


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """As in a trial (`coiler.trial.run_trial`): one intra-op thread (two spin against each other on a busy machine)."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def _other_fiber() -> FiberConfig:
    return load_named(FiberConfig, "fibers", "fiber_0p6_stiff")  # E 5 GPa (× 2), μ 0.5 (training 0.2–0.5 around 0.35)


@pytest.fixture(scope="module")
def stream():
    """One 150-tick trajectory of the other fiber: keypoints (T+1, N, 2) perceived (0.1 mm noise), controls (T+1, 3)."""
    from coiler.predictor.synthetic import fiber_for, simulate

    tr = simulate([fiber_for(_other_fiber())], 150, seed=3, noise_m=1e-4)
    return tr.keypoints_m[0], tr.controls[0]


def _observations(X: np.ndarray, U: np.ndarray, m: int):
    for t in range(len(X)):
        hist = np.stack([X[max(0, t - i)] for i in range(m, -1, -1)])
        prev = U[t - 1] if t else np.zeros(3)
        yield Observation(Keypoints(X[t], np.ones(len(X[t])), SensorStatus.OK, 0.1 * t), hist, np.zeros(3), 0.0, prev,
                          round(0.1 * t, 9))


def _one_step_error_cm(predictor, X: np.ndarray, U: np.ndarray) -> float:
    m = predictor.m
    errs = [np.linalg.norm(X[t] + predictor.dt_s * predictor.predict(X[t - m:t + 1], U[t]) - X[t + 1], axis=1)[1:].mean()
            for t in range(m, len(X) - 1)]
    return 100.0 * float(np.mean(errs))


def _drive(source, X, U) -> list[tuple[int, dict]]:
    events = []
    for obs in _observations(X, U, source.predictor.m):
        _, _, info = source.linearize(obs, np.zeros(3))
        events += [(int(round(obs.time_s * 10)), e) for e in info.get("adapt", [])]
    source.close()
    return events


FAST = OnlineAdaptConfig(first_tick=15, every_ticks=15, lag_ticks=15, steps=5, batch=16, lr=1e-3, holdout=6, min_windows=8)


def test_one_step_error_on_another_fiber_decreases_over_updates(stream):
    X, U = stream
    predictor = load_predictor(MODEL)
    shipped = _one_step_error_cm(predictor, X, U)
    source = build_source(predictor, _other_fiber(), seed=0, cfg=FAST)
    errors = []
    for obs in _observations(X, U, predictor.m):
        _, _, info = source.linearize(obs, np.zeros(3))
        if any(e["event"] == "swapped" for e in info.get("adapt", [])):
            errors.append(_one_step_error_cm(predictor, X, U))
    source.close()
    assert len(errors) >= 3, source.records
    assert errors[-1] < errors[0] and errors[-1] < 0.95 * shipped, (shipped, errors)
    assert source.summary()["physics"] is True  # pignn: data + physics residual with the fiber file's values


def test_same_seed_same_adapt_log(stream):
    X, U = stream
    X, U = X[:70], U[:70]

    def run() -> tuple[list, np.ndarray]:
        predictor = load_predictor(MODEL)
        source = build_source(predictor, _other_fiber(), seed=7, cfg=FAST)
        events = _drive(source, X, U)
        timing = ("job_ms", "join_wait_ms")
        records = [{k: v for k, v in r.items() if k not in timing} for r in source.records]
        return events, records, predictor.predict(X[:3], U[2])

    a, b = run(), run()
    assert a[0] == b[0] and a[1] == b[1]
    assert [e for _, e in a[0] if e["event"] == "swapped"], a[0]  # something was swapped in
    np.testing.assert_array_equal(a[2], b[2])


def test_same_seed_same_trial(tmp_path):
    """Two closed-loop trials with --adapt online, same seed, one process: the same adapt log and the same twists."""
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, run_trial

    task = yaml.safe_load((config_root() / "tasks" / "case1.yaml").read_text())
    task.update(name="case1_stiff", fiber="fiber_0p6_stiff")
    (tmp_path / "task.yaml").write_text(yaml.safe_dump(task))
    runs = []
    for i in range(2):
        opts = TrialOptions(controller="pignn", seed=1, runs_root=tmp_path / f"runs{i}", duration_s=4.0, adapt="online")
        s = run_trial(load_task(str(tmp_path / "task.yaml")), opts)
        ticks = [json.loads(line) for line in Path(s["run_dir"], "ticks.jsonl").read_text().splitlines()]
        runs.append((s, [t["controller_info"].get("adapt") for t in ticks], [t["twist"] for t in ticks]))
    (s0, ev0, tw0), (s1, ev1, tw1) = runs
    assert ev0 == ev1 and tw0 == tw1
    assert any(ev0) and s0["adapt"]["jobs_started"] >= 1 and s0["adapt"]["mode"] == "online"
    for key in ("updates", "rejected", "steps", "transitions", "holdout_loss_first_before"):
        assert s0["adapt"][key] == s1["adapt"][key]


def test_the_two_arm_cell_adapts_online(tmp_path):
    """A two-arm trial with --adapt online: the 3D predictor (12 inputs) is updated from the trial's own transitions
    with the physics residual, and the job is judged at its swap tick like on the planar cell. table1_d (tool rolls):
    pignn does not reach it within the 4.5 s, so the trial runs past the first swap tick (43); table1_a ends at
    success after about 1 s, before any job is judged."""
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, run_trial

    opts = TrialOptions(controller="pignn", seed=0, runs_root=tmp_path / "runs", duration_s=4.5, adapt="online")
    s = run_trial(load_task("table1_d"), opts)
    assert s["ticks"] == 45, "the trial must run its whole 4.5 s for a job to reach its swap tick"
    a = s["adapt"]
    assert a["mode"] == "online" and a["physics"] is True and a["model"].endswith("pignn_fiber_0p6_dual.pt")
    assert a["jobs_started"] >= 1 and a["updates"] + a["rejected"] >= 1 and a["transitions"] >= 40
    job = a["jobs"][0]
    assert job["swap_tick"] == job["start_tick"] + 25 and (job["accepted"] or job.get("reason"))
    ticks = [json.loads(line) for line in Path(s["run_dir"], "ticks.jsonl").read_text().splitlines()]
    events = [e["event"] for t in ticks for e in (t["controller_info"].get("adapt") or [])]
    assert events[0] == "started" and events[1] in ("swapped", "rejected")
    assert all(len(t["twist"]) == 12 for t in ticks)


def _nan_step(model, optimizer, batch, rod_params, cfg, **kw) -> dict:
    with torch.no_grad():
        for p in model.parameters():
            if p.requires_grad:
                p.fill_(float("nan"))
    return {"loss_d": float("nan")}


def _wild_step(model, optimizer, batch, rod_params, cfg, **kw) -> dict:
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.parameters():
            if p.requires_grad:
                p.add_(torch.randn(p.shape, generator=gen))
    return {"loss_d": 0.0}


@pytest.mark.parametrize("step, reason", [(_nan_step, "non-finite"), (_wild_step, "held-out loss")])
def test_bad_update_is_rejected_and_previous_weights_kept(stream, step, reason):
    X, U = stream
    X, U = X[:60], U[:60]
    predictor = load_predictor(MODEL)
    shipped = load_predictor(MODEL)
    source = build_source(predictor, _other_fiber(), seed=0, cfg=FAST, step_fn=step)
    first = predictor.module
    events = _drive(source, X, U)
    assert [e["event"] for _, e in events if e["event"] != "started"] == ["rejected"] * len(source.records)
    assert source.records and all(reason in r["reason"] for r in source.records), source.records
    assert predictor.module is first
    np.testing.assert_array_equal(predictor.predict(X[10:13], U[12]), shipped.predict(X[10:13], U[12]))
    assert all(bool(torch.isfinite(p).all()) for p in source.trainer.model.parameters())  # restored for the next job
    assert source.summary()["updates"] == 0 and source.summary()["rejected"] == len(source.records)


def test_default_config_loads_and_one_job_at_a_time(tmp_path):
    load_config()
    bad = tmp_path / "online_adapt.yaml"
    bad.write_text("every_ticks: 10\nlag_ticks: 20\n")
    with pytest.raises(ConfigError, match="lag_ticks"):
        load_config(bad)


@pytest.mark.parametrize("argv, needle", [
    (["run", "--task", "case1", "--controller", "fkm", "--adapt", "online"], "--adapt online: controller 'fkm'"),
    (["run", "--task", "case1", "--controller", "gnn_online_residual", "--adapt", "online"], "no learned predictor"),
    (["run", "--task", "case1", "--adapt", "offline"], "--adapt"),
    (["trials", "--tasks", "case1", "--controllers", "fkm,online_learning", "--adapt", "online"], "none of the controllers"),
])
def test_bad_adapt_request_is_one_line_exit_2(capsys, argv, needle):
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err and needle in lines[0], err


def test_trials_run_adapted_rows_beside_plain_ones(tmp_path, capsys):
    """`coiler trials --adapt online`: pignn and pignn+online rows (the adapted one's records carry the adapt summary)."""
    out = tmp_path / "batch"
    rc = main(["trials", "--tasks", "case1", "--controllers", "pignn,fkm", "--adapt", "online", "--seeds", "1",
               "--duration", "2.5", "--workers", "1", "--out", str(out), "--no-progress", "--json"])
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and list(doc["table"]["case1"]) == ["pignn", "pignn+online", "fkm"]
    records = [json.loads(p.read_text())["summary"] for p in (out / "records").glob("*.json")]
    by = {r["controller"]: r for r in records}
    assert "adapt" in by["pignn+online"] and by["pignn+online"]["adapt"]["jobs_started"] >= 1
    assert "adapt" not in by["pignn"] and "adapt" not in by["fkm"]


# ------------------------------------------------------------------------------------------------ executors
def _children() -> set[int]:
    """Live child processes of this process (zombies excluded)."""
    return {pid for pid in _child_pids(os.getpid()) if _alive(pid)}


def _child_pids(pid: int) -> set[int]:
    """Child processes of ``pid`` but multiprocessing's resource tracker (one per interpreter, started by the first
    "spawn" process; it ends with the interpreter)."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return {c for c in out if b"resource_tracker" not in _cmdline(c)}


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _exit_step(model, optimizer, batch, rod_params, cfg, **kw) -> dict:
    os._exit(3)  # the worker process dies in the middle of a job


def _drive_states(source, X, U) -> tuple[list, list, list]:
    """Events, records without timings, and the weights after each swap."""
    events, states = [], []
    for obs in _observations(X, U, source.predictor.m):
        _, _, info = source.linearize(obs, np.zeros(3))
        evs = info.get("adapt", [])
        events += [(int(round(obs.time_s * 10)), e) for e in evs]
        if any(e["event"] == "swapped" for e in evs):
            states.append({k: v.clone() for k, v in source.last_state.items()})
    source.close()
    timing = ("job_ms", "join_wait_ms")
    return events, [{k: v for k, v in r.items() if k not in timing} for r in source.records], states


@pytest.mark.parametrize("step", [None, _wild_step])
def test_thread_and_process_executors_give_the_same_jobs_and_weights(stream, step):
    """Same seed, same job: the worker process trains exactly as the worker thread (same draws, same ops, one thread):
    the same accept / reject log, bit-identical weights after every swap and the same predictions."""
    X, U = stream
    X, U = X[:70], U[:70]
    runs = {}
    for executor in ("thread", "process"):
        predictor = load_predictor(MODEL)
        source = build_source(predictor, _other_fiber(), seed=5, cfg=FAST.model_copy(update={"executor": executor}),
                              step_fn=step)
        assert source.executor.name == executor
        runs[executor] = (*_drive_states(source, X, U), predictor.predict(X[10:13], U[12]), source.summary())
    (ev_t, rec_t, st_t, pr_t, sum_t), (ev_p, rec_p, st_p, pr_p, sum_p) = runs["thread"], runs["process"]
    assert ev_t == ev_p and rec_t == rec_p and len(st_t) == len(st_p)
    assert len(rec_t) >= 2 and (st_t if step is None else all("held-out loss" in r["reason"] for r in rec_t)), rec_t
    for a, b in zip(st_t, st_p, strict=True):
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    np.testing.assert_array_equal(pr_t, pr_p)
    assert sum_t["executor"] == "thread" and sum_p["executor"] == "process"
    assert sum_t["updates"] == sum_p["updates"] and sum_t["rejected"] == sum_p["rejected"]
    assert not _children()


def test_dead_worker_is_a_rejected_job_and_the_trial_goes_on(stream):
    X, U = stream
    X, U = X[:60], U[:60]
    predictor = load_predictor(MODEL)
    shipped = load_predictor(MODEL)
    source = build_source(predictor, _other_fiber(), seed=0, cfg=FAST.model_copy(update={"executor": "process"}),
                          step_fn=_exit_step)
    first = predictor.module
    events = _drive(source, X, U)
    rejected = [e for _, e in events if e["event"] == "rejected"]
    assert len(rejected) >= 2 and len(rejected) == len(source.records), events
    assert all("worker died (exit code 3)" in e["reason"] for e in rejected), rejected
    assert predictor.module is first
    np.testing.assert_array_equal(predictor.predict(X[10:13], U[12]), shipped.predict(X[10:13], U[12]))
    s = source.summary()
    assert s["updates"] == 0 and s["worker_restarts"] >= 1  # each job after a death starts a new worker
    assert not _children()


@pytest.mark.parametrize("reply, needle", [
    ({"record": "not a record"}, "no record"),
    ({"record": {"job": 0, "accepted": True}, "state": {"x": np.zeros(3)}, "module": b""}, "another shape"),
    ("garbage", "worker failed"),
])
def test_garbage_reply_is_a_rejected_job(stream, reply, needle):
    """A reply that is not a well-formed result is a rejection (and the worker is replaced), never a swap."""
    X, U = stream
    predictor = load_predictor(MODEL)
    source = build_source(predictor, _other_fiber(), seed=0, cfg=FAST.model_copy(update={"executor": "process"}))
    ex = source.executor
    snap = source.buffer.snapshot(0, 10)
    ex._job, ex._reply = (0, 15, snap), reply  # as if the worker had sent it
    res = ex.result()
    assert res.module is None and not res.record["accepted"] and needle in res.record["reason"], res.record
    assert ex._proc is None  # replaced at the next job
    source.close()
    assert not _children()


def _task_file(tmp_path: Path) -> Path:
    task = yaml.safe_load((config_root() / "tasks" / "case1.yaml").read_text())
    task.update(name="case1_stiff", fiber="fiber_0p6_stiff")
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(task))
    return path


def _with_process_executor(monkeypatch) -> None:
    """Trials in this process load online_adapt.yaml with ``executor: process``."""
    import coiler.online_adapt as oa

    cfg = load_config().model_copy(update={"executor": "process"})
    monkeypatch.setattr(oa, "load_config", lambda path=None: cfg)


def test_no_worker_process_is_left_after_a_trial(tmp_path, monkeypatch):
    """A trial with the process executor ends its worker: at the end of the run, with a job still running then."""
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, run_trial

    _with_process_executor(monkeypatch)
    before = _children()
    opts = TrialOptions(controller="pignn", seed=1, runs_root=tmp_path / "runs", duration_s=3.0, adapt="online")
    s = run_trial(load_task(str(_task_file(tmp_path))), opts)
    assert s["adapt"]["executor"] == "process" and s["adapt"]["jobs_started"] == 1 and s["adapt"]["unfinished_at_end"] == 1
    assert _children() <= before


def test_sigterm_during_an_adapting_run_leaves_no_worker(tmp_path):
    """`coiler run --adapt online` (process executor) stopped by SIGTERM mid-run: exit 143 and its worker is gone."""
    import signal
    import subprocess
    import sys
    import time

    code = ("import sys; import coiler.online_adapt as oa; from coiler.cli import main; "
            "cfg = oa.load_config().model_copy(update={'executor': 'process'}); oa.load_config = lambda path=None: cfg; "
            "sys.exit(main(sys.argv[1:]))")
    cmd = [sys.executable, "-c", code, "run",
           "--task", str(_task_file(tmp_path)), "--controller", "pignn", "--adapt", "online", "--duration", "30",
           "--runs", str(tmp_path / "runs")]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        workers: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            ticks = list((tmp_path / "runs").rglob("ticks.jsonl"))
            workers = {p for p in _child_pids(proc.pid) if _alive(p)}
            if workers and ticks and ticks[0].stat().st_size > 0:
                break
            time.sleep(0.2)
        assert workers and proc.poll() is None, "no worker process seen while the run went on"
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 143, proc.stderr.read()
    time.sleep(0.5)
    assert not any(_alive(p) for p in workers), workers

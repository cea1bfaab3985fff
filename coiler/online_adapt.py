"""Online adaptation of a learned predictor during a trial (`coiler run --adapt online`).

The pignn / no_physics predictor is fine-tuned from the trial's *own* observed transitions — perceived keypoint
histories and the twists the loop commanded → the next perceived keypoints — plus (pignn) the physics residual of the
rollout form (`coiler.predictor.physics_loss.physics_loss_rollout`) with the task's fiber-file datasheet values (E, ρ,
diameter, μ). Nothing here reads the simulator: the transitions come from the `Observation`s the controller is given.

Schedule (a seed fixes a trial): counting ticks k on the loop's fixed grid, an update job starts at the first tick
k ≥ first_tick with enough windows (``min_windows`` to train on, ``holdout`` to check; tick 18 with the defaults), then
at k + every_ticks, …, each on a snapshot of the transitions up to its k; it runs beside the ticks and is joined at tick
k + lag_ticks, where its weights are swapped in (or rejected). A job's work is fixed (``steps`` gradient steps of
``batch`` windows drawn by a generator seeded from the trial seed and the job's index), so its result does not depend
on timing; a job still running at its swap tick is waited for (the wait counts in that tick's compute time,
``ctrl_adapt_ms``). torch runs one intra-op thread.

Where a job runs is ``executor``: ``process`` (`ProcessExecutor`: one worker process per trial, "spawn", niceness
+``worker_nice``, so it shares neither the loop's GIL nor its CPU priority; a trial's start waits for its start-up) or
``thread`` (`ThreadExecutor`: a worker thread of the loop's process). Both train the same `_Trainer` code with the same
draws, so they give bit-identical weights for the same job. A worker process that dies or replies garbage is a rejected
job (the next job starts a new worker from the last accepted weights); the worker is stopped at the end of the trial
(`OnlineAdaptingSource.close`, also on an exception / SIGINT / SIGTERM through the run summary), when it is garbage
collected, and it ends by itself when the loop's process goes (its pipe closes).

Safety: the newest ``holdout`` one-step windows of a snapshot are not trained on; the job's weights are rejected —
and the previous ones kept — when they hold NaN/inf or fit the held-out windows worse than the weights before the job
(one-step loss, ``reject_margin``). Each start / swap / rejection is in that tick's ``controller_info["adapt"]``; the run
summary's ``adapt`` totals them.

The update step is the offline fine-tuning step `coiler.predictor.adapt.adapt_step` (data loss + the rollout physics
residual with the new fiber's `RodParams`, gradient-norm balanced; training's input noise from a seeded generator),
applied to the parameters named in ``trainable`` (default the decoder). The tick predicts with a frozen TorchScript
module; a job trains a second, unfrozen TorchScript copy of the same file (it has the network's attributes
`adapt_step` uses) and freezes an accepted result. On the thread executor the frozen module is warmed up on the job's
thread; on the process executor it comes back as torch.jit.save bytes, loaded and warmed up on a small helper thread
of the loop's process as soon as the reply arrives (measured: load 16–19 ms and warm-up ~60 ms vs freeze 40 ms + the
same warm-up to rebuild from the state_dict, idle machine-share under load). Either way the swap on the tick is a
reference assignment.
"""

from __future__ import annotations

import copy
import io
import multiprocessing
import os
import signal
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load
from coiler.core.errors import ConfigError
from coiler.core.types import Observation, SensorStatus
from controllers.jacobian_sources import PredictorSource

ADAPT_MODES = ("online",)
ADAPTABLE_CONTROLLERS = ("pignn", "no_physics")  # learned-predictor controllers whose network is updated online


def trial_label(controller: str, mode: str | None) -> str:
    """A batch's name for a controller run with ``--adapt mode`` ("pignn+online"; the plain name without)."""
    return controller if mode is None else f"{controller}+{mode}"


def split_label(label: str) -> tuple[str, str | None]:
    """(controller, adapt mode or None) of a `trial_label`."""
    name, plus, mode = label.rpartition("+")
    return (name, mode) if plus and mode in ADAPT_MODES else (label, None)


class OnlineAdaptConfig(StrictModel):
    """configs/controllers/online_adapt.yaml: when update jobs run, how much work each does, and the safety check."""

    first_tick: int = Field(default=10, ge=1, description="earliest tick of the first job start (it starts at the first tick "
                            "from then on with min_windows training and holdout held-out windows)")
    every_ticks: int = Field(default=25, ge=1, description="ticks between job starts")
    lag_ticks: int = Field(default=25, ge=1, description="a job started at tick k is joined and swapped in at tick k + lag_ticks")
    steps: int = Field(default=5, ge=1, le=1000, description="gradient steps per job (fixed work: a seed fixes the result)")
    batch: int = Field(default=16, ge=1, le=4096, description="windows per gradient step")
    lr: float = Field(default=1e-3, gt=0.0, le=1.0, description="Adam learning rate")
    holdout: int = Field(default=6, ge=1, description="newest one-step windows held out of training for the accept check")
    min_windows: int = Field(default=8, ge=1, description="training windows a job needs (else it is not started this tick)")
    window_ticks: int = Field(default=400, ge=10, description="newest ticks of transitions a job may learn from")
    reject_margin: float = Field(default=0.0, ge=0.0, description="reject when held-out loss after > before × (1 + margin)")
    trainable: list[str] = Field(default=["decoder."], min_length=1, description="name prefixes of the parameters a job "
                                 "updates ('' = all); the rest stay as shipped")
    physics: bool | None = Field(default=None, description="physics residual in the update; None: as the model's variant "
                                 "(pignn yes, no_physics no)")
    executor: Literal["thread", "process"] = Field(default="thread", description="where jobs run: a worker thread of the "
                                                   "loop's process (shares its GIL) or one worker process per trial")
    worker_nice: int = Field(default=0, ge=0, le=19, description="niceness added to the worker process (lower CPU "
                             "priority than the loop's ticks on a busy machine); process executor only")

    @model_validator(mode="after")
    def _one_job_at_a_time(self) -> OnlineAdaptConfig:
        if self.lag_ticks > self.every_ticks:
            raise ValueError(f"lag_ticks ({self.lag_ticks}) must be <= every_ticks ({self.every_ticks}): one job at a time")
        return self


def load_config(path: Path | None = None) -> OnlineAdaptConfig:
    return load(OnlineAdaptConfig, path or config_root() / "controllers" / "online_adapt.yaml")


def check_request(mode: str | None, controller: str) -> None:
    """A one-line `ConfigError` for an --adapt request that cannot be served (unknown mode, wrong controller). Both
    cells adapt: the one-arm planar one and the two-arm one (its 3D predictor, 12 inputs; the same jobs)."""
    if mode is None:
        return
    if mode not in ADAPT_MODES:
        raise ConfigError(f"--adapt: expected one of {', '.join(ADAPT_MODES)}, got '{mode}'")
    if controller not in ADAPTABLE_CONTROLLERS:
        raise ConfigError(f"--adapt {mode}: controller '{controller}' has no learned predictor to adapt; "
                          f"use one of {', '.join(ADAPTABLE_CONTROLLERS)}")


# ------------------------------------------------------------------------------------------------ transitions
class TransitionBuffer:
    """Perceived keypoints X[k] (N, d), their confidences, the twist applied over (k−1, k] U[k], and whether tick k's
    keypoints were seen (not lost, finite). Index = tick on the loop's grid; a missed tick is marked unseen."""

    def __init__(self, N: int, d: int, n_u: int, capacity: int = 10000) -> None:
        self.X = np.zeros((capacity, N, d))
        self.C = np.zeros((capacity, N))
        self.U = np.zeros((capacity, n_u))
        self.ok = np.zeros(capacity, bool)
        self.n = 0

    def add(self, k: int, positions: np.ndarray, confidence: np.ndarray, seen: bool, twist_prev: np.ndarray) -> None:
        if k < self.n or k >= self.X.shape[0]:
            return  # a repeated tick, or past capacity: nothing more is learnt from it
        self.n = k + 1
        self.X[k], self.C[k], self.U[k] = positions, confidence, twist_prev
        self.ok[k] = bool(seen and np.all(np.isfinite(positions)))

    def snapshot(self, last_k: int, keep: int) -> Snapshot:
        a = max(0, last_k + 1 - keep)
        b = min(self.n, last_k + 1)
        return Snapshot(self.X[a:b].copy(), self.C[a:b].copy(), self.U[a:b].copy(), self.ok[a:b].copy(), a)


@dataclass(frozen=True)
class Snapshot:
    """The transitions a job learns from (copies): ticks first_k .. first_k + len − 1."""

    X: np.ndarray
    C: np.ndarray
    U: np.ndarray
    ok: np.ndarray
    first_k: int

    def windows(self, m: int, horizon: int) -> np.ndarray:
        """Start indices i of windows with seen states i .. i+m+horizon (history i..i+m, targets/controls after)."""
        span = m + 1 + horizon
        if len(self.ok) < span:
            return np.zeros(0, int)
        run = np.convolve(self.ok.astype(int), np.ones(span, int), mode="valid")
        return np.flatnonzero(run == span)

    def batch(self, idx: np.ndarray, m: int, horizon: int):
        """(history (B, m+1, N, d), controls (B, horizon, n_u), targets (B, horizon, N, d), seen (B, horizon, N)) as
        float32 tensors; controls[:, j] is the twist applied from the history's last state on, step j."""
        import torch

        hist = np.stack([self.X[i:i + m + 1] for i in idx])
        ctrl = np.stack([self.U[i + m + 1:i + m + 1 + horizon] for i in idx])
        tgt = np.stack([self.X[i + m + 1:i + m + 1 + horizon] for i in idx])
        seen = np.stack([self.C[i + m + 1:i + m + 1 + horizon] > 0.0 for i in idx])
        return tuple(torch.as_tensor(a, dtype=torch.float32) for a in (hist, ctrl, tgt, seen))


# ------------------------------------------------------------------------------------------------ the update step
def one_step_loss(model, hist, ctrl, target, seen, dt_s: float):
    """Mean over free, seen keypoints of ‖X̂(t+1) − X(t+1)‖² / (Δt·σ_out)² (the training data loss, dimensionless)."""
    import torch

    vel, _ = model.batched(hist, ctrl)
    pred = hist[:, -1] + dt_s * vel
    err = (pred - target) / (dt_s * model.out_std)
    w = model.free_mask.view(1, -1, 1) * seen.unsqueeze(-1).to(err.dtype)
    return ((err * err).sum(-1, keepdim=True) * w).sum() / torch.clamp(w.sum(), min=1.0)


# ------------------------------------------------------------------------------------------------ jobs
def _warm_up(module, history: np.ndarray, control: np.ndarray, calls: int = 3) -> None:
    """A few predictions on the job's thread: TorchScript optimises a new module on its first calls (measured: the
    first ticks after a swap took 18–32 ms to predict against ~1.5 ms), which must not happen on the tick."""
    import torch

    h = torch.as_tensor(history, dtype=torch.float32)
    u = torch.as_tensor(control, dtype=torch.float32)
    with torch.no_grad():
        for _ in range(calls):
            module.predict_with_jacobian(h, u)
            module(h, u)



@dataclass
class JobResult:
    """What a job did: its record for the log and, if accepted, the frozen module to predict with and the trained
    weights (a copy of the unfrozen model's state_dict: what a restarted worker goes on from)."""

    record: dict
    module: object | None
    state: dict | None = field(default=None, repr=False)


class _Trainer:
    """The trainable copy of the model, its optimizer and the physics parameters; `run` is one job (worker thread)."""

    def __init__(self, path: Path, metadata: dict, rod_params, cfg: OnlineAdaptConfig, physics: bool, seed: int, step_fn) -> None:
        import torch

        from coiler.predictor.export import quiet_jit

        with quiet_jit():
            self.model = torch.jit.load(str(path), map_location="cpu")
        self.model.train()
        names = [n for n, _ in self.model.named_parameters()]
        if not any(n.startswith(pre) for n in names for pre in cfg.trainable):
            raise ConfigError(f"online_adapt.yaml: field 'trainable': no parameter of {path} starts with any of {cfg.trainable}")
        for n, p in self.model.named_parameters():
            p.requires_grad_(any(n.startswith(pre) for pre in cfg.trainable))
        self.metadata = metadata
        self.m, self.N, self.dt_s = int(metadata["m"]), int(metadata["N"]), float(metadata["dt_s"])
        self.rod = rod_params
        self.cfg = cfg
        self.physics = physics
        self.seed = seed
        from coiler.predictor.adapt import config_from_metadata

        self.step_fn = step_fn
        self.predictor_cfg = config_from_metadata(metadata, str(path))
        ph = self.predictor_cfg.training.physics
        self.horizon = ph.rollout_steps if physics and ph.residual == "rollout" else 1
        self.mode = "both" if physics else "data"
        self.new_optimizer()

    def new_optimizer(self) -> None:
        import torch

        self.optimizer = torch.optim.Adam([p for p in self.model.parameters() if p.requires_grad], lr=self.cfg.lr)

    def split(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
        """(training window starts, held-out one-step window starts): the newest ``holdout`` one-step windows are held
        out, and no training window has a target at or after the first of them."""
        held = snap.windows(self.m, 1)[-self.cfg.holdout:]
        cut = held[0] if len(held) else len(snap.ok)
        train = snap.windows(self.m, self.horizon)
        return train[train + self.horizon < cut + 1], held

    def _holdout_loss(self, snap: Snapshot, idx: np.ndarray) -> float:
        import torch

        hist, ctrl, tgt, seen = snap.batch(idx, self.m, 1)
        with torch.no_grad():
            return float(one_step_loss(self.model, hist, ctrl[:, 0], tgt[:, 0], seen[:, 0], self.dt_s))

    def state(self) -> dict:
        """A copy of the trainable model's weights."""
        return {k: v.detach().clone() for k, v in self.model.state_dict().items()}

    def load_state(self, state: dict) -> None:
        """Weights to go on from (a trial's start, or a restarted worker's last accepted ones) and a fresh Adam."""
        import torch

        with torch.no_grad():
            self.model.load_state_dict(state)
        self.new_optimizer()

    def run(self, job: int, start_tick: int, snap: Snapshot, warm_up: bool = True) -> JobResult:
        """Train ``steps`` steps on the snapshot minus its newest ``holdout`` one-step windows; accept or reject.
        ``warm_up``: run the accepted module's first calls here (False where the module is sent to another process)."""
        import torch

        from coiler.predictor.export import quiet_jit

        t0 = time.perf_counter()
        torch.set_num_threads(1)
        cfg = self.cfg
        train, held = self.split(snap)
        rec = {"job": job, "start_tick": start_tick, "transitions": int(snap.ok.sum()), "train_windows": int(len(train)),
               "holdout_windows": int(len(held)), "steps": cfg.steps, "batch": cfg.batch}
        before_state = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        before = self._holdout_loss(snap, held)
        rng = np.random.default_rng([self.seed, job])
        stats: list[dict] = []
        noise = torch.Generator().manual_seed(int(rng.integers(2**63)))  # the step's input noise (training's random walk)
        try:
            for _ in range(cfg.steps):
                idx = rng.choice(train, size=min(cfg.batch, len(train)), replace=False)
                stats.append(self.step_fn(self.model, self.optimizer, snap.batch(idx, self.m, self.horizon), self.rod,
                                          self.predictor_cfg, mode=self.mode, generator=noise))
            finite = all(bool(torch.isfinite(p).all()) for p in self.model.parameters())
            after = self._holdout_loss(snap, held) if finite else float("nan")
            error = None
        except Exception as err:  # noqa: BLE001 - a failing update is rejected, the loop keeps the previous weights
            finite, after, error = False, float("nan"), f"{type(err).__name__}: {err}"
        rec.update(loss_d_first=stats[0]["loss_d"] if stats else None, loss_d_last=stats[-1]["loss_d"] if stats else None,
                   holdout_loss_before=before, holdout_loss_after=after if np.isfinite(after) else None)
        if stats and stats[-1].get("loss_p") is not None:
            rec.update(loss_p_first=stats[0]["loss_p"], loss_p_last=stats[-1]["loss_p"])
        reason = None
        if error is not None:
            reason = f"update failed ({error})"
        elif not finite or not np.isfinite(after):
            reason = "non-finite weights or loss"
        elif after > before * (1.0 + cfg.reject_margin):
            reason = f"held-out loss {after:.4g} > {before:.4g} before"
        module, state = None, None
        if reason is None:
            with quiet_jit():
                module = torch.jit.freeze(copy.deepcopy(self.model).eval(), preserved_attrs=["predict_with_jacobian", "batched"])
            if warm_up:
                _warm_up(module, snap.X[-(self.m + 1):], snap.U[-1])
            self.model.train()
            state = self.state()
        else:
            with torch.no_grad():
                self.model.load_state_dict(before_state)
            self.new_optimizer()
            rec["reason"] = reason
        rec["accepted"] = reason is None
        rec["job_ms"] = (time.perf_counter() - t0) * 1e3
        return JobResult(rec, module, state)


# ------------------------------------------------------------------------------------------------ executors
def _rejected(job: int, start_tick: int, reason: str) -> dict:
    """The record of a job that failed before it could judge itself (an exception, a dead worker, a garbage reply)."""
    return {"job": job, "start_tick": start_tick, "accepted": False, "reason": reason}


class JobExecutor(Protocol):
    """Where update jobs run. One job at a time: `submit` at its start tick, `poll` on the ticks between (cheap, never
    blocks), `result` at its swap tick (waits for it). `reset` drops a job in flight and makes the next job start from
    ``state``; `close` ends the executor (a job in flight is dropped; a later `submit` starts it again)."""

    name: str

    def submit(self, job: int, start_tick: int, snap: Snapshot) -> None: ...

    def poll(self) -> None: ...

    def result(self) -> JobResult: ...

    @property
    def busy(self) -> bool: ...

    def reset(self, state: dict) -> None: ...

    def close(self) -> None: ...


class ThreadExecutor:
    """Jobs on a worker thread of the loop's process, training the source's own `_Trainer` (it shares the loop's GIL)."""

    name = "thread"

    def __init__(self, trainer: _Trainer) -> None:
        self.trainer = trainer
        self._thread: threading.Thread | None = None
        self._result: JobResult | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None

    def _work(self, job: int, k: int, snap: Snapshot) -> None:
        try:
            self._result = self.trainer.run(job, k, snap)
        except BaseException as err:  # noqa: BLE001 - reported as a rejection at the swap tick
            self._result = JobResult(_rejected(job, k, f"job failed ({type(err).__name__}: {err})"), None)

    def submit(self, job: int, start_tick: int, snap: Snapshot) -> None:
        self._thread = threading.Thread(target=self._work, args=(job, start_tick, snap), daemon=True,
                                        name=f"coiler-adapt-{job}")
        self._thread.start()

    def poll(self) -> None:
        pass

    def result(self) -> JobResult:
        self._thread.join()
        self._thread = None
        return self._result

    def reset(self, state: dict) -> None:
        self.close()
        self.trainer.load_state(state)

    def close(self) -> None:
        """Waits for a job still running (a thread cannot be stopped); its result is dropped."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None


@dataclass(frozen=True)
class WorkerSpec:
    """What a worker process builds its `_Trainer` from (picklable: ``step_fn`` a module-level function)."""

    path: str
    metadata: dict
    rod_params: object
    cfg: OnlineAdaptConfig
    physics: bool
    seed: int
    step_fn: object


def _to_numpy(state: dict) -> dict:
    """A state_dict as numpy arrays (pickled by value: no shared-memory tensors across the pipe)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in state.items()}


def _worker_main(conn, spec: WorkerSpec) -> None:
    """The worker process: one `_Trainer` (then ("ready",)); each ("job", job, tick, snapshot, state|None) message is answered with
    {"record", "state" (numpy), "module" (the frozen module, torch.jit.save bytes)}; ends on "stop" or a closed pipe
    (the loop's process has gone). SIGINT is ignored: the loop's process ends the worker. It runs ``worker_nice``
    lower in CPU priority than the loop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if spec.cfg.worker_nice:
        os.nice(spec.cfg.worker_nice)
    import torch

    torch.set_num_threads(1)
    trainer = _Trainer(Path(spec.path), spec.metadata, spec.rod_params, spec.cfg, spec.physics, spec.seed, spec.step_fn)
    try:
        conn.send(("ready",))
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg[0] != "job":
            return
        _, job, k, snap, state = msg
        try:
            if state is not None:
                trainer.load_state({n: torch.from_numpy(a) for n, a in state.items()})
            res = trainer.run(job, k, snap, warm_up=False)
            data = None
            if res.module is not None:
                buf = io.BytesIO()
                torch.jit.save(res.module, buf)
                data = buf.getvalue()
            reply = {"record": res.record, "state": None if res.state is None else _to_numpy(res.state), "module": data}
        except BaseException as err:  # noqa: BLE001 - reported as a rejection at the swap tick
            reply = {"record": _rejected(job, k, f"job failed ({type(err).__name__}: {err})"), "state": None, "module": None}
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            return


def _stop_worker(proc, conn, timeout_s: float = 2.0) -> None:
    """Ask a worker process to end, then terminate / kill it; joined either way (no orphan, no zombie)."""
    try:
        conn.send(("stop",))
    except (BrokenPipeError, OSError, ValueError):
        pass
    proc.join(timeout_s)
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout_s)
    if proc.is_alive():
        proc.kill()
        proc.join()
    conn.close()


class ProcessExecutor:
    """Jobs in one long-lived worker process ("spawn", torch one thread), started at construction so its start-up
    overlaps the trial's set-up. The worker trains its own `_Trainer` exactly as `ThreadExecutor` does (same seeded
    draws, same ops, so the same weights); an accepted job comes back as its state_dict and its frozen module's
    torch.jit.save bytes. The loop side loads and warms the module up on a helper thread as soon as the reply arrives
    (torch runs it, mostly without the GIL), so the swap tick only assigns it. A worker that dies or replies garbage
    is a rejected job; the next job starts a new worker from the last accepted weights (as after a rejection)."""

    name = "process"

    def __init__(self, spec: WorkerSpec, expected: dict, m: int) -> None:
        self.spec = spec
        self.m = m
        self._shapes = {k: tuple(v.shape) for k, v in expected.items()}
        self._state: dict | None = None  # weights the next job must start from (None: the worker's own)
        self._last: dict = _to_numpy(expected)  # the last accepted weights (a new worker starts from them)
        self._proc = None
        self._conn = None
        self._finalizer = None
        self._ready = False
        self._job: tuple[int, int, Snapshot] | None = None
        self._reply = None
        self._builder: threading.Thread | None = None
        self._built: JobResult | None = None
        self.build_ms: list[float] = []
        self.restarts = 0
        self._start()

    def _start(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_worker_main, args=(child, self.spec), daemon=True, name="coiler-adapt-worker")
        proc.start()
        child.close()
        self._proc, self._conn, self._ready = proc, parent, False
        self._finalizer = weakref.finalize(self, _stop_worker, proc, parent)

    def wait_ready(self) -> None:
        """Wait for the worker's start-up (torch import, model load): at a trial's start, not on a tick. A worker that
        dies meanwhile is left for the first job to find (a rejected job)."""
        while self._proc is not None and not self._ready and self._job is None:
            try:
                if self._conn.poll(0.05):
                    msg = self._conn.recv()
                    self._ready = msg == ("ready",)
                    if not self._ready:
                        return
                elif not self._proc.is_alive():
                    return
            except (EOFError, OSError):
                return

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def busy(self) -> bool:
        return self._job is not None

    def submit(self, job: int, start_tick: int, snap: Snapshot) -> None:
        if self._proc is None:
            self._start()
            self.restarts += 1
        self._job, self._reply, self._built, self._builder = (job, start_tick, snap), None, None, None
        state, self._state = self._state, None
        try:
            self._conn.send(("job", job, start_tick, snap, state))
        except (BrokenPipeError, OSError) as err:
            self._reply = err  # the worker has gone: the job is rejected at its swap tick

    def _receive(self, wait: bool) -> None:
        """The reply, if there is one (wait: until it comes or the worker dies)."""
        if self._reply is not None:
            return
        try:
            while not self._conn.poll(0.02 if wait else 0):
                if not wait:
                    return
                if not self._proc.is_alive():
                    if self._conn.poll(0):
                        break
                    self._reply = EOFError(f"worker died (exit code {self._proc.exitcode})")
                    return
            reply = self._conn.recv()
            if reply == ("ready",):  # the start-up message of a worker started at this job
                self._ready = True
                self._receive(wait)
                return
            self._reply = reply
        except (EOFError, OSError) as err:
            self._proc.join(1.0)
            self._reply = EOFError(f"worker died (exit code {self._proc.exitcode})") if not self._proc.is_alive() else err
        except Exception as err:  # noqa: BLE001 - an unreadable reply is garbage
            self._reply = ValueError(f"unreadable reply ({type(err).__name__}: {err})")

    def _build(self) -> None:
        """The reply as a `JobResult`: checked, its module loaded from bytes and warmed up (helper thread or swap tick)."""
        import torch

        from coiler.predictor.export import quiet_jit

        t0 = time.perf_counter()
        job, k, snap = self._job
        reply = self._reply
        try:
            if isinstance(reply, BaseException):
                raise reply
            rec = reply["record"]
            if not isinstance(rec, dict) or not isinstance(rec.get("accepted"), bool):
                raise ValueError("worker returned garbage (no record)")
            if not rec["accepted"]:
                self._built = JobResult(rec, None)
                return
            state = reply["state"]
            if not isinstance(state, dict) or {n: tuple(np.shape(a)) for n, a in state.items()} != self._shapes:
                raise ValueError("worker returned garbage (weights of another shape)")
            if not all(np.all(np.isfinite(a)) for a in state.values()):
                raise ValueError("worker returned garbage (non-finite weights)")
            with quiet_jit():
                module = torch.jit.load(io.BytesIO(reply["module"]), map_location="cpu")
            _warm_up(module, snap.X[-(self.m + 1):], snap.U[-1])
            self._built = JobResult(rec, module, state)
        except BaseException as err:  # noqa: BLE001 - a dead worker / garbage reply is a rejected job
            reason = str(err) if isinstance(err, EOFError) and "worker died" in str(err) else \
                f"worker failed ({type(err).__name__}: {err})"
            self._built = JobResult(_rejected(job, k, reason), None)
            self._discard_worker()
        finally:
            self.build_ms.append((time.perf_counter() - t0) * 1e3)

    def _discard_worker(self, busy: bool = False) -> None:
        """End this worker (terminated when ``busy``: a job in flight is dropped); the next job starts a new one from
        the last accepted weights."""
        if self._proc is not None:
            if busy and self._proc.is_alive():
                self._proc.terminate()
            self._finalizer()
            self._proc, self._conn = None, None
        self._state = self._last

    def poll(self) -> None:
        if self._job is None or self._builder is not None:
            return
        self._receive(wait=False)
        if self._reply is not None:
            self._builder = threading.Thread(target=self._build, daemon=True, name="coiler-adapt-load")
            self._builder.start()

    def result(self) -> JobResult:
        if self._builder is not None:
            self._builder.join()
        else:
            self._receive(wait=True)
            self._build()
        res = self._built
        if res.state is not None:
            self._last = res.state
            import torch

            res = JobResult(res.record, res.module, {n: torch.from_numpy(a) for n, a in res.state.items()})
        self._job, self._reply, self._builder, self._built = None, None, None, None
        return res

    def reset(self, state: dict) -> None:
        """A trial's start: a job in flight is dropped (the worker is ended: it would train on), the next job loads
        ``state`` with a fresh Adam."""
        if self._job is not None:
            if self._builder is not None:
                self._builder.join()
            self._discard_worker(busy=self._reply is None)
            self._job, self._reply, self._builder, self._built = None, None, None, None
        self._last = _to_numpy(state)
        self._state = self._last
        self.wait_ready()

    def close(self) -> None:
        """The end of a trial: the worker is stopped (a job in flight is terminated, its result dropped) and joined."""
        if self._builder is not None:
            self._builder.join()
        busy = self._job is not None and self._reply is None
        self._job, self._reply, self._builder, self._built = None, None, None, None
        self._discard_worker(busy=busy)


# ------------------------------------------------------------------------------------------------ the model source
class OnlineAdaptingSource:
    """A `controllers.jacobian_sources.JacobianSource`: the learned predictor's linearisation (as `PredictorSource`), with
    the update jobs of the module docstring run on the side by ``executor`` (`ThreadExecutor` / `ProcessExecutor`).
    ``predictor`` is the frozen `TorchScriptPredictor` the controller was built with; its module is replaced by each
    accepted job's. `close` (the end of a trial; `summary` calls it) ends a worker process."""

    def __init__(self, predictor, trainer: _Trainer, cfg: OnlineAdaptConfig, n_u: int, executor: JobExecutor) -> None:
        self.predictor = predictor
        self.trainer = trainer
        self.cfg = cfg
        self.executor = executor
        self.history_len = max(2, int(predictor.m) + 1)
        self.n_u = n_u
        self._initial_module = predictor.module
        self._initial_state = trainer.state()
        self.executor_fallback: str | None = None  # why the process executor asked for is not the one used
        self._clear()

    def reset(self) -> None:
        """A trial's start: the shipped weights again, no transitions, no job (and a worker process started up)."""
        self.executor.reset(self._initial_state)
        self._clear()

    def _clear(self) -> None:
        self.predictor.module = self._initial_module
        self.buffer = TransitionBuffer(self.predictor.N, self.predictor.d, self.n_u)
        self.records = []
        self.last_state = None
        self._job = 0
        self._next_start = self.cfg.first_tick
        self._swap_tick: int | None = None
        self._waits_ms: list[float] = []
        self._unfinished = 0

    def probe(self, obs: Observation) -> np.ndarray | None:
        return None

    def _tick(self, obs: Observation) -> int:
        return int(round(obs.time_s / self.trainer.dt_s))

    def _join(self, k: int, events: list[dict]) -> None:
        t0 = time.perf_counter()
        res = self.executor.result()
        wait_ms = (time.perf_counter() - t0) * 1e3
        self._waits_ms.append(wait_ms)
        self._swap_tick = None
        rec = dict(res.record, swap_tick=k, join_wait_ms=wait_ms)
        self.records.append(rec)
        if res.module is not None:
            self.predictor.module = res.module
            self.last_state = res.state
            events.append({"event": "swapped", **{key: rec[key] for key in ("job", "holdout_loss_before", "holdout_loss_after",
                                                                             "loss_d_last") if key in rec}})
        else:
            events.append({"event": "rejected", "job": rec.get("job"), "reason": rec.get("reason")})

    def _maybe_start(self, k: int, events: list[dict]) -> None:
        if self.executor.busy or k < self._next_start:
            return
        snap = self.buffer.snapshot(k, self.cfg.window_ticks)
        train, held = self.trainer.split(snap)
        if len(train) < self.cfg.min_windows or len(held) < self.cfg.holdout:
            return
        self._swap_tick = k + self.cfg.lag_ticks
        self._next_start = k + self.cfg.every_ticks
        events.append({"event": "started", "job": self._job, "transitions": int(snap.ok.sum())})
        self.executor.submit(self._job, k, snap)
        self._job += 1

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        t0 = time.perf_counter()
        k = self._tick(obs)
        kp = obs.keypoints
        d = self.predictor.d
        self.buffer.add(k, np.asarray(obs.history_m[-1], float)[:, :d], np.asarray(kp.confidence, float),
                        kp.status != SensorStatus.LOST, np.asarray(obs.previous_twist, float))
        events: list[dict] = []
        if self.executor.busy and self._swap_tick is not None and k >= self._swap_tick:
            self._join(k, events)
        elif self.executor.busy:
            self.executor.poll()
        self._maybe_start(k, events)
        adapt_ms = (time.perf_counter() - t0) * 1e3
        t1 = time.perf_counter()
        f0, jac = self.predictor.jacobian(obs.history_m, u_ref)
        info: dict = {"predict_ms": (time.perf_counter() - t1) * 1e3, "adapt_ms": adapt_ms}
        if events:
            info["adapt"] = events
        return np.asarray(f0, float).reshape(-1), np.asarray(jac, float), info

    def close(self) -> None:
        """The end of a trial: a job still running is dropped (not swapped in); a worker process is stopped."""
        self._unfinished = max(self._unfinished, int(self.executor.busy))
        self.executor.close()

    def summary(self) -> dict:
        """The run summary's ``adapt`` entry (ends a job still running at the end, and the worker process)."""
        self.close()
        recs = self.records
        accepted = [r for r in recs if r.get("accepted")]
        jobs_ms = [r["job_ms"] for r in recs if "job_ms" in r]
        build_ms = getattr(self.executor, "build_ms", [])
        return {
            "mode": "online",
            "executor": self.executor.name,
            "executor_fallback": self.executor_fallback,
            "model": str(self.predictor.path),
            "physics": self.trainer.physics,
            "rod_params": {"bending_stiffness_nm2": self.trainer.rod.bending_stiffness_nm2,
                           "mass_per_length_kg_m": self.trainer.rod.mass_per_length_kg_m,
                           "friction": self.trainer.rod.friction} if self.trainer.rod is not None else None,
            "jobs_started": self._job,
            "updates": len(accepted),
            "rejected": len(recs) - len(accepted),
            "unfinished_at_end": self._unfinished,
            "steps": sum(int(r.get("steps", 0)) for r in accepted),
            "transitions": int(self.buffer.ok[: self.buffer.n].sum()),
            "holdout_loss_first_before": recs[0].get("holdout_loss_before") if recs else None,
            "holdout_loss_last_after": accepted[-1].get("holdout_loss_after") if accepted else None,
            "job_ms_max": max(jobs_ms) if jobs_ms else None,
            "join_wait_ms_max": max(self._waits_ms) if self._waits_ms else None,
            "module_load_ms_max": max(build_ms) if build_ms else None,
            "worker_restarts": getattr(self.executor, "restarts", 0),
            "config": self.cfg.model_dump(),
            "jobs": recs,
        }


def rod_params_for(fiber, metadata: dict, where: str):
    """The physics residual's parameters from the task's fiber file (datasheet E, ρ, diameter, μ) and the model's
    physics settings (tolerance, strain reference, weights): `coiler.predictor.adapt.rod_params_for`."""
    from coiler.predictor.adapt import config_from_metadata, meta_from_metadata
    from coiler.predictor.adapt import rod_params_for as _rod_params_for

    return _rod_params_for(fiber.model_dump(), config_from_metadata(metadata, where), meta_from_metadata(metadata), where)


def attach_online(controller, controller_name: str, task, seed: int, cfg: OnlineAdaptConfig | None = None,
                  step_fn=None) -> OnlineAdaptingSource:
    """Replace the learned-predictor source of a built pignn / no_physics controller by an `OnlineAdaptingSource`;
    returns it (its `summary` goes into the run summary)."""
    check_request("online", controller_name)
    source = getattr(controller, "source", None)
    if not isinstance(source, PredictorSource) or not hasattr(source.predictor, "module"):
        raise ConfigError(f"--adapt online: controller '{controller_name}' has no TorchScript predictor source to adapt")
    adapting = build_source(source.predictor, task.fiber, seed, cfg, step_fn, where=str(task.fiber_source or task.fiber.name))
    controller.source = adapting
    return adapting


def build_source(predictor, fiber, seed: int, cfg: OnlineAdaptConfig | None = None, step_fn=None,
                 where: str = "fiber") -> OnlineAdaptingSource:
    """An `OnlineAdaptingSource` around a loaded `TorchScriptPredictor` for a fiber (`FiberConfig`: the physics term's
    datasheet values); ``seed`` seeds the jobs' batch draws; ``step_fn`` the update step (default
    `coiler.predictor.adapt.adapt_step`)."""
    from coiler.predictor.adapt import adapt_step

    cfg = cfg or load_config()
    step_fn = step_fn or adapt_step
    physics = bool(predictor.metadata.get("physics_loss")) if cfg.physics is None else cfg.physics
    rod = rod_params_for(fiber, predictor.metadata, where=where) if physics else None
    trainer = _Trainer(Path(predictor.path), predictor.metadata, rod, cfg, physics, seed, step_fn)
    executor: JobExecutor = ThreadExecutor(trainer)
    fallback = None
    if cfg.executor == "process":
        spec = WorkerSpec(str(predictor.path), predictor.metadata, rod, cfg, physics, seed, step_fn)
        try:
            executor = ProcessExecutor(spec, trainer.state(), trainer.m)
        except (AssertionError, OSError) as err:  # e.g. inside a daemonic process, which may not have children
            fallback = f"process executor unavailable ({type(err).__name__}: {err}); jobs run on a thread"
    source = OnlineAdaptingSource(predictor, trainer, cfg, int(predictor.n_u), executor)
    source.executor_fallback = fallback
    return source

"""`coiler bench predictor`: latency of the TorchScript predictor, batch 1, one intra-op thread.

Times the scripted module's ``forward`` and ``predict_with_jacobian`` (the MPC's linearisation) through
the numpy `Predictor` wrapper the loop uses (``--raw`` times the bare module calls on ready tensors).
Targets (issue 4): forward ≤ 1 ms, forward + Jacobian ≤ 3 ms (medians). ``torch.set_num_threads(1)``:
a second intra-op thread gave 30–300 ms spikes on this machine class.
``--cpp BINARY`` also times the C++ example (examples/cpp, built with CMake) on the same input and model, so the
C++ figures (``cpp_forward_ms_median``, ``cpp_jacobian_ms_median``) come from the same run and machine load.
``--cell dual`` times the two-arm cell's 3D predictor (d = 3, n_u = 12: the shipped pignn for cell ``dual_two_arm`` and
the fiber's length, from the models manifest) on a hanging-fiber input; aims (issue 14): forward ≤ 1 ms, forward +
Jacobian ≤ 2 ms (medians).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from coiler.core.checks import in_file, int_range
from coiler.core.config import load_named
from coiler.core.errors import DataError
from coiler.core.schemas import FiberConfig
from coiler.predictor.inputs_file import write_inputs
from coiler.predictor.manifest import select


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", type=in_file, default=None, help="TorchScript model (default: the shipped pignn for --fiber)")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber name for the default model")
    parser.add_argument("--cell", choices=["planar", "dual"], default="planar",
                        help="planar: the one-arm 2D predictor; dual: the two-arm cell's 3D predictor (n_u = 12)")
    parser.add_argument("--iterations", type=int_range(1, 10000000), default=2000, help="timed calls per method (>= 1)")
    parser.add_argument("--warmup", type=int_range(0, 10000000), default=200, help="untimed calls first (>= 0)")
    parser.add_argument("--raw", action="store_true", help="time the bare module on tensors instead of the numpy wrapper")
    parser.add_argument("--cpp", type=Path, default=None, help="built examples/cpp coiler_predict binary: time it too")


def _stats(ts: list[float]) -> tuple[float, float, float]:
    ts = sorted(ts)
    n = len(ts)
    return ts[n // 2] * 1e3, ts[int(0.95 * (n - 1))] * 1e3, ts[-1] * 1e3


def run(args: argparse.Namespace) -> dict:
    import torch

    from coiler.predictor.export import default_model_path, load_predictor

    torch.set_num_threads(1)
    dual = args.cell == "dual"
    path = args.model or (_dual_model(args.fiber) if dual else default_model_path(args.fiber, "pignn"))
    p = load_predictor(path)
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, p.N)
    base = np.zeros((p.N, p.d))
    if dual and p.d == 3:  # a fiber hanging between two grippers 0.4 m apart, 0.4 m above the table
        base[:, 0] = 0.4 * (s - 0.5)
        base[:, 1] = 0.3
        base[:, 2] = 0.4 - 0.2 * np.sin(np.pi * s)
    else:
        base[:, 0] = 0.5 * s
        base[:, 1] = 0.1 * np.sin(np.pi * s)
    history = np.stack([base + 1e-3 * k * rng.normal(size=base.shape) for k in range(p.m + 1)])
    if dual:
        control = np.tile([0.02, -0.01, 0.015, 0.1, -0.05, 0.08], 2)[: p.n_u]
        control = np.concatenate([control, np.zeros(max(0, p.n_u - len(control)))])
    else:
        control = np.array([0.03, -0.02, 0.1][: p.n_u] + [0.0] * max(0, p.n_u - 3))
    if args.raw:
        h, u = torch.tensor(history, dtype=torch.float32), torch.tensor(control, dtype=torch.float32)
        fwd = lambda: p.module(h, u)  # noqa: E731
        jac = lambda: p.module.predict_with_jacobian(h, u)  # noqa: E731
    else:
        fwd = lambda: p.predict(history, control)  # noqa: E731
        jac = lambda: p.jacobian(history, control)  # noqa: E731
    out = {}
    with torch.no_grad():
        for name, fn in (("forward", fwd), ("jacobian", jac)):
            for _ in range(args.warmup):
                fn()
            ts = []
            for _ in range(args.iterations):
                t = time.perf_counter()
                fn()
                ts.append(time.perf_counter() - t)
            med, p95, mx = _stats(ts)
            out[f"{name}_ms_median"] = round(med, 4)
            out[f"{name}_ms_p95"] = round(p95, 4)
            out[f"{name}_ms_max"] = round(mx, 4)
    if args.cpp is not None:
        out.update(_time_cpp(args.cpp, path, history, control, p.predict(history, control), args.iterations, args.warmup))
    jac_target = 2.0 if dual else 3.0
    out.update(model=str(path), cell=args.cell, N=p.N, d=p.d, n_u=p.n_u, threads=torch.get_num_threads(),
               iterations=args.iterations, raw=bool(args.raw), n_parameters=p.metadata.get("n_parameters"),
               forward_target_ms=1.0, jacobian_target_ms=jac_target,
               forward_ok=out["forward_ms_median"] <= 1.0, jacobian_ok=out["jacobian_ms_median"] <= jac_target)
    return out


def _dual_model(fiber_name: str) -> Path:
    """The shipped pignn of the two-arm cell for the fiber's length (models manifest; one-line error if none)."""
    from coiler.predictor.export import MODELS_DIR

    fiber = load_named(FiberConfig, "fibers", fiber_name)
    return select(MODELS_DIR, "dual_two_arm", fiber.length_m, "pignn", ("torchscript",), wanted_for=f"bench predictor --cell dual (fiber '{fiber_name}')")


def _time_cpp(binary: Path, model: Path, history, control, velocities, iterations: int, warmup: int) -> dict:
    """Run the C++ example on the bench's input; its medians under ``cpp_*`` keys (and its outputs checked against ours)."""

    if not Path(binary).is_file():
        raise DataError(f"{binary}: no such C++ binary (build examples/cpp with CMake first, see docs/predictor.md)")
    with tempfile.TemporaryDirectory() as tmp:
        inputs = write_inputs(Path(tmp) / "inputs.txt", history[None], control[None])
        res = subprocess.run([str(binary), str(model), str(inputs), "--iterations", str(iterations), "--warmup", str(warmup)],
                             capture_output=True, text=True)
    if res.returncode != 0:
        raise DataError(f"{binary}: exited with {res.returncode}: {res.stderr.strip()[:300]}")
    cpp = json.loads(res.stdout.strip().splitlines()[-1])
    return {"cpp_forward_ms_median": round(cpp["forward_ms_median"], 4), "cpp_jacobian_ms_median": round(cpp["jacobian_ms_median"], 4),
            "cpp_threads": cpp["threads"],
            "cpp_max_abs_diff_m_s": float(np.abs(np.asarray(cpp["cases"][0]["velocities_m_s"]) - np.ravel(velocities)).max())}

"""Seeded fuzzing of everything a user feeds coiler: every case is a one-line exit 2 or a valid run.

Random mutations (fixed seed, so a failure is reproducible: the message names the seed, the case and the mutation) of
- the task, fiber and config YAML files (structural: a field set to NaN/inf/a string/a list/..., scaled, deleted, an
  unknown key, a list resized; textual: truncated, non-UTF-8, bit flips, YAML garbage) → ``coiler run`` for 0.2 s;
- CLI numbers of run, collect, bench mpc/predictor, trials, eval-model, make-task (NaN, inf, negative, huge, not a
  number, ...; the valid values in the pool are small so that a valid case stays short);
- the bytes of a TorchScript model, a training checkpoint, a dataset (.h5) and a recordings .npz (bit flips,
  truncation, zeroed blocks, random bytes) → bench predictor / export / fit-fkm / collect --from-npz, in one child
  process (a native library that aborts on a corrupt file would otherwise take pytest down).
No case may raise out of `coiler.cli.main`, hang (30 s alarm), or exit 2 with anything but one ``coiler: error:`` line.
``COILER_FUZZ_SEED`` / ``COILER_FUZZ_SCALE`` explore other seeds / more cases.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from fuzz_inputs import EVIL_NUMBERS, mutate_bytes, mutate_doc, mutate_text, run_case

from coiler.cli import main
from coiler.core.config import config_root

SEED = int(os.environ.get("COILER_FUZZ_SEED", "20261215"))
SCALE = float(os.environ.get("COILER_FUZZ_SCALE", "1"))
HERE = Path(__file__).resolve().parent
CONFIG_FILES = ["loop.yaml", "rig.yaml", "camera.yaml", "robot.yaml", "perception.yaml", "controllers/mpc.yaml",
                "controllers/motion.yaml"]


def _n(k: int) -> int:
    return max(1, int(round(k * SCALE)))


def _report(failures: list[str]) -> str:
    return f"{len(failures)} fuzz case(s) failed (seed {SEED}):\n" + "\n\n".join(failures)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    assert main(["calibrate", "--out", str(d / "calib.json")]) == 0
    return d


def _run_args(d: Path, task: str) -> list[str]:
    return ["run", "--task", task, "--controller", "fkm", "--duration", "0.2", "--runs", str(d / "runs"),
            "--calibration", str(d / "calib.json")]


def test_fuzz_yaml_files(base, monkeypatch, capsys):
    """Task, fiber and config YAML mutations → `coiler run` (0.2 s, fkm) is a one-line exit 2 or a valid run."""
    rng = random.Random(SEED)
    d = base
    task_doc = yaml.safe_load((config_root() / "tasks/case1.yaml").read_text())
    fiber_doc = yaml.safe_load((config_root() / "fibers/fiber_0p6.yaml").read_text())
    configs = d / "configs"
    shutil.copytree(config_root(), configs)
    failures, kinds = [], {}
    for i in range(_n(36)):
        target = rng.choice(["task", "task", "fiber", "config", "config"])
        textual = rng.random() < 0.25
        if target == "task":
            src_text, doc, path = (config_root() / "tasks/case1.yaml").read_text(), task_doc, d / f"task_{i}.yaml"
            task_path = path
        elif target == "fiber":
            src_text, doc, path = (config_root() / "fibers/fiber_0p6.yaml").read_text(), fiber_doc, d / f"fiber_{i}.yaml"
            task_path = d / f"task_for_fiber_{i}.yaml"
            task_path.write_text(yaml.safe_dump({**task_doc, "fiber": str(path)}))
        else:
            name = rng.choice(CONFIG_FILES)
            src_text = (config_root() / name).read_text()
            doc, path, task_path = yaml.safe_load(src_text), configs / name, config_root() / "tasks/case1.yaml"
        if textual:
            data, what = mutate_text(src_text, rng)
            path.write_bytes(data)
        else:
            new, what = mutate_doc(doc, rng)
            path.write_text(yaml.safe_dump(new))
        if target == "config":
            monkeypatch.setenv("COILER_CONFIGS", str(configs))
        res = run_case(_run_args(d, str(task_path)))
        monkeypatch.delenv("COILER_CONFIGS", raising=False)
        if target == "config":
            shutil.copy(config_root() / name, configs / name)  # restore for the next case
        kinds[res["kind"]] = kinds.get(res["kind"], 0) + 1
        if res["kind"] not in ("ok-error", "ok-run"):
            failures.append(f"case {i}: {target} {path.name if target != 'config' else name}: {what}\n"
                            f"  -> {res['kind']} rc={res['rc']}\n{res['stderr']}")
    print(f"yaml fuzz (seed {SEED}): {kinds}")
    assert not failures, _report(failures)
    assert kinds.get("ok-error", 0) >= 10  # the mutations do reach the validation (a fuzz that only runs is no test)


def _numbers_cases(d: Path, rng: random.Random) -> list[tuple[list[str], str]]:
    def num(valid: list[str], most: float | None = None) -> str:
        """A small valid value (35 %) or an evil one; with ``most``, evil values that parse to a valid number above it
        (e.g. ' 2 ', '1_0', '1e3') are left out, so that a valid case stays short."""
        if rng.random() < 0.35:
            return rng.choice(valid)
        pool = [v for v in EVIL_NUMBERS if most is None or not _parses_above(v, most)]
        return rng.choice(pool)

    cases = []
    for _ in range(_n(10)):
        cases.append(["collect", "--samples", num(["40", "60"], 200), "--traj-len", num(["3", "10"], 100), "--noise-m", num(["0", "0.001"]),
                      "--length-m", num(["0.5", "0.8"]), "--friction", num(["0.1", "1.5"]), "--stiffness-scale", num(["0.5", "2"]),
                      "--seed", num(["0", "7"]), "--out", str(d / "n.h5")])
    for _ in range(_n(6)):
        cases.append(["bench", "mpc", "--problems", num(["1", "2"], 10), "--ticks", num(["1", "3"], 10), "--motion-steps", num(["5", "20"], 2000),
                      "--seed", num(["0", "3"])])
    for _ in range(_n(4)):
        cases.append(["bench", "predictor", "--iterations", num(["1", "3"], 1000), "--warmup", num(["0", "1"], 1000)])
    for _ in range(_n(6)):
        cases.append(["run", "--task", "case1", "--controller", "fkm", "--seed", num(["0", "5"]), "--duration", num(["0.1", "0.2"], 0.5),
                      "--runs", str(d / "runs"), "--calibration", str(d / "calib.json")])
    for _ in range(_n(4)):
        cases.append(["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", num(["0"], 0), "--runs", str(d / "runs")])
    for _ in range(_n(4)):
        cases.append(["eval-model", "--data", str(d / "ds.h5"), "--horizon", num(["1", "2"], 5)])
    for _ in range(_n(6)):
        # make-task: at least one number is bad, so no case drives the rig for long
        args = {"--curvature": num(["3", "-2"]), "--jitter": num(["0.1"]), "--settle": num(["0.1"]), "--tolerance": num(["0.01"]),
                "--time-limit": num(["20"])}
        key = rng.choice(list(args))
        args[key] = rng.choice(["nan", "inf", "-1", "1e308", "abc"])
        path = " ".join(rng.choice(["0.3", "0.2", "nan", "inf", "1e9", "-5", "x"]) for _ in range(3))
        cases.append(["make-task", "--name", "fz", "--path", path, "--out", str(d / "fz.yaml"),
                      *[t for kv in args.items() for t in kv]])
    return cases


def _parses_above(text: str, most: float) -> bool:
    try:
        return float(text) > most
    except ValueError:
        return False


def test_fuzz_cli_numbers(base, capsys):
    """Random numbers (NaN, inf, negative, huge, not numbers, small valid ones) in the numeric options of the commands."""
    rng = random.Random(SEED + 1)
    d = base
    assert main(["collect", "--samples", "120", "--traj-len", "20", "--out", str(d / "ds.h5")]) == 0
    failures, kinds = [], {}
    for i, argv in enumerate(_numbers_cases(d, rng)):
        res = run_case(argv)
        kinds[res["kind"]] = kinds.get(res["kind"], 0) + 1
        if res["kind"] not in ("ok-error", "ok-run"):
            failures.append(f"case {i}: coiler {' '.join(repr(a) if ' ' in a or not a else a for a in argv)}\n"
                            f"  -> {res['kind']} rc={res['rc']}\n{res['stderr']}")
    print(f"numbers fuzz (seed {SEED}): {kinds}")
    assert not failures, _report(failures)
    assert kinds.get("ok-error", 0) >= 10 and kinds.get("ok-run", 0) >= 1


def _recordings_npz(path: Path, rng: np.random.Generator, mutate: str | None) -> str:
    T, N = 12, 13
    kp = np.cumsum(rng.normal(0, 1e-3, (2, T, N, 2)), axis=1) + np.linspace(0, 0.6, N)[None, None, :, None] * [1, 0]
    arrays = {"keypoints_m": kp, "controls": rng.normal(0, 0.01, (2, T, 3)), "dt_s": np.array(0.1), "fixed_nodes": np.array([0]),
              "control_layout": np.array(json.dumps([{"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"}]))}
    what = "valid"
    if mutate:
        key = mutate
        choice = rng.integers(5)
        if choice == 0:
            arrays.pop(key)
            what = f"without '{key}'"
        elif choice == 1:
            arrays[key] = np.full_like(np.asarray(arrays[key], float), np.nan) if np.asarray(arrays[key]).dtype.kind == "f" else np.array("{[")
            what = f"'{key}' NaN / broken"
        elif choice == 2:
            arrays[key] = np.zeros((3, 1))
            what = f"'{key}' wrong shape"
        elif choice == 3:
            arrays[key] = np.array(["a", "b"])
            what = f"'{key}' strings"
        else:
            arrays[key] = np.array(-1.0)
            what = f"'{key}' = -1"
    np.savez(path, **arrays)
    return what


def test_fuzz_file_bytes(base, tmp_path):
    """Mutated bytes of a model, a checkpoint, a dataset and a recordings .npz: one-line exit 2 or a valid run,
    in one child process (a native crash on a corrupt file fails this test and names the case)."""
    import torch

    from coiler.core.config import load_named
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, PLANAR_TWIST, DatasetMeta
    from coiler.predictor.export import MODELS_DIR
    from coiler.predictor.train import build_model, save_checkpoint

    rng = random.Random(SEED + 2)
    nrng = np.random.default_rng(SEED)
    d = tmp_path
    cfg = load_named(PredictorConfig, "predictor", "default")
    meta = DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=tuple(PLANAR_TWIST),
                       control_names=tuple(PLANAR_CONTROL_NAMES), fiber={"name": "fiber_0p6", "length_m": 0.6})
    torch.manual_seed(0)
    save_checkpoint(d / "src.ckpt", build_model(meta, cfg), meta, cfg, {"best_val_cm": 1.0})
    assert main(["collect", "--samples", "60", "--traj-len", "20", "--out", str(d / "src.h5")]) == 0
    sources = {
        "model": (MODELS_DIR / "pignn_fiber_0p6.pt", lambda p: ["bench", "predictor", "--model", p, "--iterations", "2", "--warmup", "0"]),
        "checkpoint": (d / "src.ckpt", lambda p: ["export", "--checkpoint", p, "--out", str(d / "e.pt"), "--no-pt2"]),
        "dataset": (d / "src.h5", lambda p: ["fit-fkm", "--data", p, "--out", str(d / "j.npz")]),
    }
    cases, described = [], []
    for name, (src, argv) in sources.items():
        data = src.read_bytes()
        for k in range(_n(8)):
            new, what = mutate_bytes(data, rng)
            path = d / f"{name}_{k}{src.suffix}"
            path.write_bytes(new)
            cases.append({"argv": argv(str(path))})
            described.append(f"{name} {path.name}: {what}")
    for k in range(_n(8)):
        path = d / f"rec_{k}.npz"
        key = rng.choice([None, "keypoints_m", "controls", "dt_s", "fixed_nodes", "control_layout"])
        what = _recordings_npz(path, nrng, key)
        if rng.random() < 0.3:
            new, bwhat = mutate_bytes(path.read_bytes(), rng)
            path.write_bytes(new)
            what += f", then {bwhat}"
        cases.append({"argv": ["collect", "--from-npz", str(path), "--out", str(d / f"rec_{k}.h5")]})
        described.append(f"recordings {path.name}: {what}")
    (d / "cases.json").write_text(json.dumps(cases))
    try:
        proc = subprocess.run([sys.executable, str(HERE / "fuzz_inputs.py"), str(d / "cases.json")], capture_output=True,
                              text=True, timeout=180, cwd=HERE.parent)
        stdout, rc, stderr = proc.stdout, proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as err:  # stuck in native code, where the per-case alarm cannot reach
        stdout = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
        rc, stderr = "timeout (hang)", ""
    results, started = {}, -1
    for line in stdout.splitlines():
        if not line.startswith("{"):
            continue  # e.g. a command's own stdout if it escaped the capture
        rec = json.loads(line)
        if "start" in rec:
            started = rec["start"]
        else:
            results[rec["i"]] = rec
    failures = []
    if rc != 0:
        failures.append(f"child process ended (rc {rc}) in case {started}: {described[started]}\n{stderr[-1500:]}")
    kinds = {}
    for i, rec in results.items():
        kinds[rec["kind"]] = kinds.get(rec["kind"], 0) + 1
        if rec["kind"] not in ("ok-error", "ok-run"):
            failures.append(f"case {i}: {described[i]}\n  -> {rec['kind']} rc={rec['rc']}\n{rec['stderr']}")
    print(f"bytes fuzz (seed {SEED}): {kinds}")
    assert not failures, _report(failures)
    assert len(results) == len(cases) and kinds.get("ok-error", 0) >= 10

"""Record predictor inputs from a short seeded closed-loop trial and write them in coiler_predict's input format.

    python examples/cpp/record_inputs.py --task case1 --out examples/cpp/data/fiber_0p6_case1_s0.txt
    python examples/cpp/record_inputs.py --task case4 --out examples/cpp/data/fiber_1p0_case4_s0.txt

Runs ``coiler run --task TASK --seed SEED --duration DURATION`` in a temporary runs folder and takes, at evenly spaced
ticks, the perceived keypoints of the last m+1 ticks (oldest first) and the twist applied at the tick before — exactly
the (history, control) the MPC linearises the predictor at. Format (see coiler_predict.cpp and docs/predictor.md)::

    coiler-predictor-inputs 1 CASES M1 N D NU
    <M1*N*D history values, oldest state first, keypoint, axis> <NU control values>     (one case per line)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def record(task: str, seed: int, duration_s: float, cases: int, m: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(histories (cases, m+1, N, d) m, controls (cases, n_u)) from a seeded trial's ticks.jsonl."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "coiler.cli", "run", "--task", task, "--seed", str(seed), "--duration", str(duration_s), "--json"]
        out = subprocess.run(cmd, cwd=tmp, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
        run_dir = Path(tmp) / json.loads(out)["run_dir"]
        ticks = [json.loads(line) for line in (run_dir / "ticks.jsonl").read_text().splitlines()]
    kp = np.array([t["keypoints_m"] for t in ticks], float)
    tw = np.array([t["twist"] for t in ticks], float)
    picks = np.linspace(m + 1, len(ticks) - 1, cases).round().astype(int)
    return np.stack([kp[k - m:k + 1] for k in picks]), np.stack([tw[k - 1] for k in picks])


def write_inputs(path: Path, histories: np.ndarray, controls: np.ndarray) -> None:
    c, m1, n, d = histories.shape
    lines = [f"coiler-predictor-inputs 1 {c} {m1} {n} {d} {controls.shape[1]}"]
    for h, u in zip(histories, controls):
        lines.append(" ".join(f"{v:.9g}" for v in np.concatenate([h.ravel(), u]).astype(np.float32)))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_inputs(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse an inputs file back into float32 (histories, controls)."""
    text = "\n".join(line.split("#", 1)[0] for line in Path(path).read_text(encoding="utf-8").splitlines())
    tok = text.split()
    if tok[:2] != ["coiler-predictor-inputs", "1"]:
        raise ValueError(f"{path}: not a coiler-predictor-inputs 1 file")
    c, m1, n, d, nu = (int(v) for v in tok[2:7])
    vals = np.array(tok[7:], dtype=np.float32).reshape(c, m1 * n * d + nu)
    return vals[:, : m1 * n * d].reshape(c, m1, n, d), vals[:, m1 * n * d:]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=2.0, help="trial length, s")
    ap.add_argument("--cases", type=int, default=6)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    write_inputs(a.out, *record(a.task, a.seed, a.duration, a.cases))
    print(a.out)


if __name__ == "__main__":
    main()

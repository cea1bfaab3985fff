"""Record predictor inputs from a short seeded closed-loop trial and write them in coiler_predict's input format.

    python examples/cpp/record_inputs.py --task case1 --out examples/cpp/data/fiber_0p6_case1_s0.txt
    python examples/cpp/record_inputs.py --task case4 --out examples/cpp/data/fiber_1p0_case4_s0.txt

Runs ``coiler run --task TASK --seed SEED --duration DURATION`` in a temporary runs folder and takes, at evenly spaced
ticks, the perceived keypoints of the last m+1 ticks (oldest first) and the twist applied at the tick before — exactly
the (history, control) the MPC linearises the predictor at. The file format: `coiler.predictor.inputs_file`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from coiler.predictor.inputs_file import write_inputs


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

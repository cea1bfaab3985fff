"""The predictor-inputs text file read by the C++ example (examples/cpp/coiler_predict.cpp) and written by its tools.

Format, version 1 (whitespace-separated numbers; ``#`` starts a comment)::

    coiler-predictor-inputs 1 CASES M1 N D NU
    <M1*N*D history values: oldest state first, then keypoint 0..N-1, then axis> <NU control values>   (per case)

history in metres and control in the model's control layout (docs/predictor.md); values are float32, written with 9
significant digits so that they read back bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coiler.core.errors import DataError

MAGIC = "coiler-predictor-inputs"
VERSION = 1


def write_inputs(path: Path | str, histories: np.ndarray, controls: np.ndarray) -> Path:
    """histories (cases, m+1, N, d) m, controls (cases, n_u) → the file at ``path``."""
    path = Path(path)
    h = np.asarray(histories, np.float32)
    u = np.asarray(controls, np.float32).reshape(h.shape[0], -1)
    c, m1, n, d = h.shape
    lines = [f"{MAGIC} {VERSION} {c} {m1} {n} {d} {u.shape[1]}"]
    lines += [" ".join(f"{v:.9g}" for v in np.concatenate([hc.ravel(), uc])) for hc, uc in zip(h, u)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def read_inputs(path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """The file at ``path`` → float32 (histories (cases, m+1, N, d), controls (cases, n_u)); one-line `DataError` if malformed."""
    path = Path(path)
    text = "\n".join(line.split("#", 1)[0] for line in path.read_text(encoding="utf-8").splitlines())
    tok = text.split()
    if tok[:2] != [MAGIC, str(VERSION)] or len(tok) < 7:
        raise DataError(f"{path}: header must be '{MAGIC} {VERSION} CASES M1 N D NU'")
    c, m1, n, d, nu = (int(v) for v in tok[2:7])
    per_case = m1 * n * d + nu
    if len(tok) - 7 != c * per_case:
        raise DataError(f"{path}: expected {c} cases of {per_case} numbers, got {len(tok) - 7} numbers")
    vals = np.array(tok[7:], dtype=np.float32).reshape(c, per_case)
    return vals[:, : m1 * n * d].reshape(c, m1, n, d), vals[:, m1 * n * d:]

"""`coiler fit-fkm`: the FKM + MPC baseline's offline model — one quasi-static Jacobian fitted to a dataset.

"Forward kinematics model + MPC" (the paper's [11-13]) learns the map from gripper twist to keypoint velocities offline
and does not adapt online. Ours is the least-squares J in Ẋ ≈ J·u over the training split (velocities from consecutive
truth-free *perceived* keypoints), a constant (N·d, n_u) matrix saved as .npz with its provenance.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

from controllers.jacobian_sources import fit_constant_jacobian


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, required=True, help="dataset (coiler collect)")
    parser.add_argument("--out", type=Path, required=True, help="output .npz (e.g. coiler/models/fkm_fiber_0p6.npz)")


def fit(ds) -> tuple[np.ndarray, int, float]:
    """(J, samples, relative residual) over the dataset's training split."""
    vel, ctl = [], []
    for name in ds.names("train"):
        tr = ds.trajectories[name]
        vel.append((np.diff(tr.keypoints_m, axis=0) / ds.meta.dt_s).reshape(len(tr.controls) - 1, -1))
        ctl.append(tr.controls[:-1])
    V, U = np.vstack(vel), np.vstack(ctl)
    J = fit_constant_jacobian(V, U)
    resid = float(np.linalg.norm(V - U @ J.T) / max(np.linalg.norm(V), 1e-12))
    return J, len(U), resid


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor.dataset import read_dataset

    ds = read_dataset(args.data)
    J, n, resid = fit(ds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"N": ds.meta.N, "d": ds.meta.d, "n_u": ds.meta.n_u, "dt_s": ds.meta.dt_s, "fiber": ds.meta.fiber,
            "data_sha256": ds.sha256, "samples": n, "command": "coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:])}
    np.savez(args.out, J=J, metadata=json.dumps(meta))
    return {"out": str(args.out), "samples": n, "relative_residual": resid}


def load_fkm(path: Path, n_out: int, n_u: int) -> tuple[np.ndarray, dict]:
    """J and metadata from a fit-fkm file; one-line `DataError` if missing or of the wrong size."""
    from coiler.errors import DataError

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: FKM model file not found (make it with coiler fit-fkm)")
    try:
        with np.load(path) as z:
            J, meta = np.asarray(z["J"], float), json.loads(str(z["metadata"]))
    except (OSError, KeyError, ValueError) as err:
        raise DataError(f"{path}: not a fit-fkm file ({type(err).__name__})") from None
    if J.shape != (n_out, n_u):
        raise DataError(f"{path}: J has shape {J.shape}, expected {(n_out, n_u)}")
    return J, meta

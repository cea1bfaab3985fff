"""The FKM + MPC baseline's offline model: one quasi-static Jacobian J in Ẋ ≈ J·u, fitted to a dataset's training split.

"Forward kinematics model + MPC" (the paper's [11-13]) learns the map from gripper twist to keypoint velocities offline
and does not adapt online. J is the least-squares fit over the training split (velocities from consecutive truth-free
*perceived* keypoints), a constant (N·d, n_u) matrix stored as .npz with its provenance (`coiler fit-fkm` writes it).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from coiler.core.errors import DataError
from coiler.predictor.manifest import verify
from controllers.jacobian_sources import fit_constant_jacobian


def fit_fkm(ds) -> tuple[np.ndarray, int, float]:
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


def save_fkm(path: Path, J: np.ndarray, metadata: dict) -> Path:
    """Write J and its provenance (JSON metadata) to ``path`` (.npz)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, J=J, metadata=json.dumps(metadata))
    return path


def load_fkm(path: Path, n_out: int, n_u: int) -> tuple[np.ndarray, dict]:
    """J and metadata from a fit-fkm file; one-line `DataError` if missing or of the wrong size."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: FKM model file not found (make it with coiler fit-fkm)")

    verify(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            J, meta = np.asarray(z["J"], float), json.loads(str(z["metadata"]))
    except (OSError, KeyError, ValueError, TypeError, EOFError, NotImplementedError, zipfile.BadZipFile, zlib.error) as err:
        raise DataError(f"{path}: not a fit-fkm file ({type(err).__name__})") from None
    if J.shape != (n_out, n_u):
        raise DataError(f"{path}: J has shape {J.shape}, expected {(n_out, n_u)}")
    if not np.all(np.isfinite(J)):
        raise DataError(f"{path}: J holds NaN/inf")
    return J, meta

"""`coiler fit-fkm`: fit the FKM + MPC baseline's constant Jacobian to a dataset (`coiler.predictor.fkm`) and save it."""

from __future__ import annotations

import argparse
import shlex
import sys

from coiler.core.checks import in_file, out_file
from coiler.predictor.dataset import read_dataset
from coiler.predictor.fkm import fit_fkm, save_fkm


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=in_file, required=True, help="dataset (coiler collect)")
    parser.add_argument("--out", type=out_file(".npz"), required=True, help="output .npz (e.g. coiler/models/fkm_fiber_0p6.npz)")


def run(args: argparse.Namespace) -> dict:
    ds = read_dataset(args.data)
    J, n, resid = fit_fkm(ds)
    meta = {"N": ds.meta.N, "d": ds.meta.d, "n_u": ds.meta.n_u, "dt_s": ds.meta.dt_s, "fiber": ds.meta.fiber,
            "control_layout": list(ds.meta.control_layout),
            "data_sha256": ds.sha256, "samples": n, "command": "coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:])}
    save_fkm(args.out, J, meta)
    return {"out": str(args.out), "samples": n, "relative_residual": resid}

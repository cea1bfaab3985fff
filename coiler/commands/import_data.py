"""`coiler import`: real marker recordings (.npz) → a dataset file (see `coiler.predictor.recordings` for the rules).

``coiler import --positions F.npz --driven 0,1,-2,-1 [--fiber F.yaml] [--rate-hz R] [--split ...] --out D.h5``:
controls are the driven markers' velocities at the model rate, rest lengths are measured, the recordings' names and
the split are kept, physical parameters come from ``--fiber`` or are marked unknown. Which ends are held still in a
recording is detected (``--still-tol-m``) or given per recording (``--driven-per-recording F.json``).
"""

from __future__ import annotations

import argparse
import shlex
import sys

from coiler.core.checks import float_range, in_file, out_file, seed
from coiler.predictor.dataset import write_dataset
from coiler.predictor.recordings import (
    DEFAULT_RATE_HZ,
    DEFAULT_STILL_TOL_M,
    check_held_out,
    convert,
    load_fiber,
    load_per_recording,
    load_positions,
    parse_nodes,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--positions", type=in_file, required=True, help=".npz with positions_m (F, T, N, d), rate_hz, optional file_ids")
    parser.add_argument("--driven", required=True, help="driven markers, e.g. 0,1,-2,-1 (negative = from the end)")
    parser.add_argument("--driven-per-recording", type=in_file, default=None,
                        help="JSON {file_id: [markers]}: the markers actively driven in that recording (others held still, checked)")
    parser.add_argument("--fixed", default="", help="markers that never move in any recording (checked), e.g. 0")
    parser.add_argument("--fiber", type=in_file, default=None, help="fiber file (YAML, RecordedFiber); default: physical parameters unknown")
    parser.add_argument("--rate-hz", type=float_range(0.0, lo_open=True, unit="Hz"), default=None,
                        help="model rate to resample to (default 10 Hz, the loop's rate)")
    parser.add_argument("--split", default="seeded", help="seeded (70/15/15 by recording), train, val, test, or a JSON file of file ids")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the seeded split")
    parser.add_argument("--still-tol-m", type=float_range(0.0, 1.0, lo_open=True, unit="m"), default=None,
                        help="an end moving less than this is held still; a fixed/still marker moving more is refused (default 0.02)")
    parser.add_argument("--name", default=None, help="the cable's name when no --fiber is given (default: the .npz's stem)")
    parser.add_argument("--out", type=out_file(".h5"), required=True, help="dataset file to write (.h5)")


def run(args: argparse.Namespace) -> dict:
    check_held_out(args.positions, args.split)
    x, rate, ids = load_positions(args.positions)
    N = x.shape[2]
    driven = parse_nodes(args.driven, N, "--driven")
    fixed = parse_nodes(args.fixed, N, "--fixed") if args.fixed.strip() else []
    fiber = load_fiber(args.fiber).as_dict() if args.fiber else None
    per = load_per_recording(args.driven_per_recording) if args.driven_per_recording else None
    command = "coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and sys.argv[0].endswith("coiler") else \
        f"coiler import --positions {args.positions} --driven {args.driven}"
    meta, trajs, split = convert(x, rate, ids, driven, where=str(args.positions),
                                 rate_hz_out=args.rate_hz or DEFAULT_RATE_HZ, fixed=fixed, fiber=fiber,
                                 name=args.name or args.positions.stem.split("_")[0], per_recording=per, split=args.split,
                                 seed=args.seed, still_tol_m=args.still_tol_m or DEFAULT_STILL_TOL_M, command=command)
    path = write_dataset(args.out, meta, trajs, split)
    still = {t.file_id: sorted(set(meta.driven_nodes) - set(t.driven_nodes or ())) for t in trajs.values()}
    return {"out": str(path), "recordings": len(trajs), "N": meta.N, "d": meta.d, "n_u": meta.n_u, "dt_s": meta.dt_s,
            "resampled_from_hz": rate, "samples": sum(len(t.controls) - 1 for t in trajs.values()),
            "split": {k: len(v) for k, v in split.items()}, "rest_lengths_m": [round(v, 4) for v in meta.rest_lengths_m],
            "length_m": round(sum(meta.rest_lengths_m), 4), "physical": meta.fiber.get("physical"),
            "recordings_with_a_still_end": sum(1 for v in still.values() if v)}

"""`coiler collect`: record a training dataset (HDF5, see `coiler.predictor.dataset`).

Sources:
- ``synthetic`` — the self-contained planar rod simulator (`coiler.predictor.synthetic`); fast, no rig.
- ``rig`` — the PyBullet rig (`sim_rig`) driven by random gripper twists through the motion generator
  (`coiler.predictor.rig_collect`); keypoints perceived by the shipped perception stack on the rendered camera
  (``--perception camera``, the default) or the rig's truth + Gaussian noise (``--perception noise``, faster).
- ``--from-npz FILE`` — convert your own recordings (see `coiler.predictor.dataset.from_arrays` for the keys).

``--cell dual`` records on the two-arm cell instead (`coiler.predictor.dual_collect`; implies ``--source rig``): random
12-D twists of both tools, 3D keypoints from the calibrated two-view sensor (``--perception camera``) or the truth + noise.

The paper's 10 000 samples per fiber is the default size (``--samples``), split 70/15/15 by trajectory.
``--seconds S`` (instead of ``--samples``) records S seconds at 10 Hz — a short recording of a new fiber for
`coiler adapt`: S*10 transitions in n = max(3, ⌈S*10 / min(traj-len, 50)⌉) trajectories of ⌊S*10 / n⌋ transitions each,
so even a 10 s recording splits by trajectory into train / val / test (3 trajectories of 33: one each; 30 s: 6 of 50,
split 4 / 1 / 1; 100 s: 20 of 50, 14 / 3 / 3).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
import zipfile
import zlib

import numpy as np

from coiler.core.checks import float_range, in_file, int_range, out_file, seed
from coiler.core.config import load_named, validate
from coiler.core.errors import ConfigError, DataError
from coiler.core.schemas import FiberConfig, retag_length
from coiler.parallel import default_workers
from coiler.predictor.dataset import from_arrays, read_dataset, write_dataset
from coiler.predictor.rig_collect import collect_rig
from coiler.predictor.synthetic import make_dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--source", choices=["synthetic", "rig"], default="synthetic", help="where the data comes from")
    parser.add_argument("--cell", choices=["planar", "dual"], default="planar",
                        help="planar: the one-arm cell; dual: the two-arm 3D cell (rig only, d = 3, n_u = 12)")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or path (configs/fibers)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--samples", type=int_range(1, 10_000_000), default=10000, help="total transitions (paper: 10 000)")
    size.add_argument("--seconds", type=float_range(0.0, 1_000_000.0, lo_open=True, unit="s"), default=None,
                      help="a short recording of S seconds at the 10 Hz sample rate (S*10 transitions, for `coiler adapt`) in "
                           "trajectories of <= 5 s, >= 3 of them (train/val/test by trajectory)")
    parser.add_argument("--traj-len", type=int_range(3, 1_000_000), default=100, help="transitions per trajectory (10 Hz)")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the fiber draws, motions and split")
    parser.add_argument("--perception", choices=["camera", "noise"], default="camera",
                        help="rig keypoints: the camera + MarkerSensor, or truth + --noise-m Gaussian noise")
    parser.add_argument("--calibration", type=in_file, default=None,
                        help="camera calibration file for --perception camera (default: calibrate once, cached in $COILER_CACHE)")
    parser.add_argument("--workers", type=int_range(1, 1024), default=None,
                        help="--source rig: record trajectories in N processes (default: the cores); the dataset is the same for any N")
    parser.add_argument("--noise-m", type=float_range(0.0, 0.05, unit="m"), default=5e-4, help="std of the keypoint noise added to the truth (m), [0, 0.05]")
    parser.add_argument("--no-randomize", action="store_true", help="do not randomise friction/stiffness/damping per trajectory")
    parser.add_argument("--stiffness-scale", type=float_range(0.0, lo_open=True), default=1.0, help="multiply the fiber's E (for an 'untrained fiber')")
    parser.add_argument("--friction", type=float_range(), default=None,
                        help="override the nominal friction coefficient (the randomised friction is it × the fiber's friction_scale)")
    parser.add_argument("--length-m", type=float_range(), default=None, help="override the fiber length (m)")
    parser.add_argument("--from-npz", type=in_file, default=None, help="convert an .npz of your own recordings instead")
    parser.add_argument("--out", type=out_file(".h5", ".hdf5"), required=True, help="output .h5 file")


def _npz(args) -> tuple:
    """Convert an .npz of recordings; anything unreadable or malformed in it is a one-line `DataError`."""

    try:
        with np.load(args.from_npz, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise DataError(f"{args.from_npz}: a single .npy array, expected an .npz archive of named arrays")
            for key in ("keypoints_m", "controls", "dt_s", "fixed_nodes", "control_layout"):
                if key not in z:
                    raise DataError(f"{args.from_npz}: missing array '{key}' (need keypoints_m, controls, dt_s, fixed_nodes, control_layout)")
            layout = json.loads(str(z["control_layout"]))
            if not isinstance(layout, list) or not all(isinstance(g, dict) for g in layout):
                raise DataError(f"{args.from_npz}: 'control_layout' must be a JSON list of {{\"node\", \"inputs\"}} objects")
            return from_arrays(z["keypoints_m"], z["controls"], float(z["dt_s"]), np.atleast_1d(z["fixed_nodes"]).tolist(), layout,
                               control_names=json.loads(str(z["control_names"])) if "control_names" in z else None,
                               keypoints_true_m=z["keypoints_true_m"] if "keypoints_true_m" in z else None,
                               gripper_pose=z["gripper_pose"] if "gripper_pose" in z else None,
                               seed=args.seed, command=_command(), source="numpy")
    except DataError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, OSError, EOFError, NotImplementedError,
            zipfile.BadZipFile, zlib.error) as err:
        raise DataError(f"{args.from_npz}: not a readable .npz of recordings ({type(err).__name__}: "
                        f"{str(err).splitlines()[0][:80] if str(err) else ''})") from None


def _check_overrides(fiber, args):
    """--length-m/--friction/--stiffness-scale must give a fiber inside FiberConfig's physical ranges; returns that
    fiber (the randomisation scales then apply around its values, on either source)."""
    updates = {}
    if args.length_m is not None:  # the derived fiber's name says its new length (the name-length rule of FiberConfig)
        updates["length_m"] = args.length_m
        updates["name"] = retag_length(fiber.name, args.length_m)
    if args.friction is not None:
        updates["friction"] = args.friction
    if args.stiffness_scale != 1.0:
        updates["youngs_modulus_pa"] = fiber.youngs_modulus_pa * args.stiffness_scale
    if not updates:
        return fiber
    try:
        return validate(FiberConfig, {**fiber.model_dump(), **updates}, "command line (--length-m/--friction/--stiffness-scale)")
    except ConfigError as err:
        raise ConfigError(str(err).replace("youngs_modulus_pa", "youngs_modulus_pa (fiber E × --stiffness-scale)")) from None


def _layout(args) -> tuple[int, int]:
    """(trajectories, transitions per trajectory) of the recording: ``--samples`` in trajectories of ``--traj-len``, or
    ``--seconds`` S (`coiler.predictor.adapt.short_recording_layout`)."""
    if args.seconds is None:
        return max(3, math.ceil(args.samples / args.traj_len)), args.traj_len
    from coiler.predictor.adapt import short_recording_layout

    return short_recording_layout(args.seconds, args.traj_len)


def _command() -> str:
    """The command line as recorded in the dataset, without --workers (which does not change the data)."""
    argv, out, skip = sys.argv[1:], [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--workers":
            skip = True
        elif not a.startswith("--workers="):
            out.append(a)
    return "coiler " + " ".join(shlex.quote(a) for a in out)


def run(args: argparse.Namespace) -> dict:
    t0 = time.perf_counter()
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: expected a positive number of workers, got {args.workers}")
    if args.cell == "dual":
        if args.from_npz is not None:
            raise ConfigError("--cell dual: records on the two-arm rig; --from-npz converts recordings (use one or the other)")
        if args.calibration is not None:
            raise ConfigError("--calibration: not used with --cell dual (its cameras are calibrated from board images rendered in the rig)")
        args.source = "rig"
    if args.workers not in (None, 1) and (args.source != "rig" or args.from_npz is not None):
        raise ConfigError("--workers: only --source rig collects in parallel (the synthetic source is batched in one process)")
    if args.from_npz is not None:
        meta, trajs = _npz(args)
    else:
        fiber = load_named(FiberConfig, "fibers", args.fiber)
        overridden = _check_overrides(fiber, args)
        n_traj, traj_len = _layout(args)
        args.traj_len = traj_len
        if args.source == "synthetic":
            named = fiber.model_copy(update={"name": overridden.name})  # the overrides themselves are make_dataset's
            meta, trajs = make_dataset(named, n_traj, args.traj_len, seed=args.seed, noise_m=args.noise_m,
                                       randomize=not args.no_randomize, stiffness_scale=args.stiffness_scale,
                                       friction=args.friction, length_m=args.length_m, command=_command())
        elif args.cell == "dual":
            from coiler.predictor.dual_collect import collect_dual

            meta, trajs = collect_dual(overridden, n_traj, args.traj_len, seed=args.seed, noise_m=args.noise_m,
                                       randomize=not args.no_randomize, command=_command(), perception=args.perception,
                                       workers=default_workers() if args.workers is None else args.workers)
        else:
            meta, trajs = collect_rig(overridden, n_traj, args.traj_len, seed=args.seed, noise_m=args.noise_m,
                                      randomize=not args.no_randomize, command=_command(), perception=args.perception,
                                      calibration_path=args.calibration,
                                      workers=default_workers() if args.workers is None else args.workers)
    path = write_dataset(args.out, meta, trajs)
    ds = read_dataset(path)
    return {"path": str(path), "cell": args.cell, "source": meta.source, "trajectories": len(ds.trajectories),
            "samples": ds.n_samples(), "train_samples": ds.n_samples("train"), "val_samples": ds.n_samples("val"),
            "test_samples": ds.n_samples("test"), "N": meta.N, "d": meta.d, "n_u": meta.n_u, "dt_s": meta.dt_s,
            "recorded_s": round(ds.n_samples() * meta.dt_s, 3), "seconds": round(time.perf_counter() - t0, 2),
            "fiber": meta.fiber.get("name", ""), "sha256": ds.sha256}

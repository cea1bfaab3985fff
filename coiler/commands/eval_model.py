"""`coiler eval-model`: parses the command line and runs the study of `coiler.predictor.eval_study` (1-step and H-step
rollout errors on a dataset's test split, and the DEFORM protocol with ``--protocol deform``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from coiler.core.checks import in_file, int_range
from coiler.core.errors import DataError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=in_file, required=True, help="dataset .h5; its test split is used")
    parser.add_argument("--pignn", type=in_file, default=None, help="PIGNN model (.pt or .ckpt); default: the shipped one")
    parser.add_argument("--no-physics", type=in_file, default=None, help="'w/o physical' model; default: the shipped one")
    parser.add_argument("--fractions-dir", type=Path, default=None, help="folder with <variant>_f<fraction>.pt/.ckpt")
    parser.add_argument("--untrained-data", type=in_file, default=None, help="dataset of an untrained fiber (test split used)")
    parser.add_argument("--horizon", type=int_range(1, 1000), default=10, help="rollout steps (paper: 10)")
    parser.add_argument("--protocol", choices=["windows", "deform"], default="windows",
                        help="windows: pignn / no_physics / baselines on H-step windows; deform: --model on whole test recordings")
    parser.add_argument("--model", type=in_file, default=None, help="--protocol deform: the model (.pt or .ckpt)")


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor import eval_study  # torch: imported when the command runs, not when the CLI starts

    if args.protocol == "deform":
        if args.model is None:
            raise DataError("--protocol deform needs --model M.pt (or .ckpt)")
        return eval_study.evaluate_deform(args.data, args.model, args.horizon)
    if args.fractions_dir is not None and not args.fractions_dir.is_dir():
        raise DataError(f"--fractions-dir {args.fractions_dir}: not a folder")
    return eval_study.evaluate_windows(args.data, args.horizon, pignn=args.pignn, no_physics=args.no_physics,
                                       fractions_dir=args.fractions_dir, untrained_data=args.untrained_data)

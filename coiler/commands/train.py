"""`coiler train`: train the PIGNN on a dataset (progress on stderr, checkpoints under runs/, early stopping).

``--variants pignn,no_physics`` trains the physics-informed model and the same network without the
physics term ("w/o physical": same data, seed and schedule); ``structured`` the physics-structured model (a rod step
with identified parameters + the same network as a residual, `coiler.predictor.structured`, no physics loss); ``--fractions 0.1,0.3,1.0`` repeats that on
those fractions of the training trajectories (the data-fraction study of `coiler eval-model`).
Each run leaves ``<out>/<variant>_f<fraction>.ckpt`` (+ ``.log.json``) and, with ``--export``, a
TorchScript ``.pt`` beside it.

Without ``--variants`` the variant is the one that wins on that kind of data (`default_variants`): ``structured`` for
real recordings (`coiler import`: DEFORM DLO1–5, about 4× lower deform_l1 than either network at the same budget,
docs/structured.md), ``pignn`` (the paper's method) for the cells' own data, where structured wins only with 10 % of the
data and marginally with all of it.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from coiler.core.checks import in_file, int_range, out_dir, seed
from coiler.core.config import load_named
from coiler.core.errors import ConfigError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset
from coiler.predictor.manifest import cell_name

VARIANTS = ("pignn", "no_physics", "structured")


def default_variants(meta) -> list[str]:
    """The variant trained when none is asked for: ``structured`` on real recordings (cells ``recorded_*``: every control
    is a recorded marker's velocity), where it wins clearly; ``pignn`` elsewhere."""
    cell = cell_name(meta.d, meta.n_u, list(meta.control_layout), meta.N) or ""
    return ["structured"] if cell.startswith("recorded_") else ["pignn"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=in_file, required=True, help="dataset .h5 (from `coiler collect`)")
    parser.add_argument("--config", default="default", help="configs/predictor/<name>.yaml or a path")
    parser.add_argument("--out", type=out_dir, default="runs/train", help="folder for checkpoints (git-ignored runs/)")
    parser.add_argument("--seed", type=seed, default=None, help="override the config's seed")
    parser.add_argument("--epochs", type=int_range(1, 1_000_000), default=None, help="override the config's epochs")
    parser.add_argument("--variants", default=None,
                        help="comma list of pignn, no_physics, structured (default: structured for recordings, else pignn)")
    parser.add_argument("--fractions", default=None, help="comma list of training-data fractions (default: the config's)")
    parser.add_argument("--export", action="store_true", help="also write <out>/<variant>_f<fraction>.pt (TorchScript)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar / epoch lines")


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor.train import train

    cfg = load_named(PredictorConfig, "predictor", args.config)
    tc_over = {}
    if args.seed is not None:
        tc_over["seed"] = args.seed
    if args.epochs is not None:
        tc_over["epochs"] = args.epochs
    variants = [v.strip() for v in args.variants.split(",") if v.strip()] if args.variants is not None else None
    for v in variants or ():
        if v not in VARIANTS:
            raise ConfigError(f"--variants: unknown variant '{v}' (expected {', '.join(VARIANTS)})")
    try:
        fractions = [float(f) for f in args.fractions.split(",")] if args.fractions else [cfg.training.data_fraction]
    except ValueError:
        raise ConfigError(f"--fractions: expected comma-separated numbers in (0, 1], got '{args.fractions}'") from None
    if any(not 0 < f <= 1 for f in fractions):
        raise ConfigError(f"--fractions: each must be in (0, 1], got {fractions}")
    ds = read_dataset(args.data)
    if variants is None:
        variants = default_variants(ds.meta)
        print(f"coiler train: --variants {','.join(variants)} (the default for this data)", file=sys.stderr)
    command = "coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and sys.argv[0].endswith("coiler") else f"coiler train --data {args.data} --config {args.config}"
    runs = {}
    for frac in fractions:
        for variant in variants:
            phys = cfg.training.physics.model_copy(update={"enabled": variant == "pignn"})
            tc = cfg.training.model_copy(update=dict(tc_over, data_fraction=frac, physics=phys))
            structure = cfg.model.structure.model_copy(update={"enabled": variant == "structured"})
            run_cfg = cfg.model_copy(update={"training": tc, "model": cfg.model.model_copy(update={"structure": structure})})
            name = f"{variant}_f{frac:g}"
            res = train(ds, run_cfg, args.out, command=command, progress=not args.quiet, name=name)
            entry = {"checkpoint": str(res.checkpoint), "best_val_cm": round(res.best_val_cm, 4), "best_epoch": res.best_epoch,
                     "epochs_run": res.epochs_run, "seconds": round(res.seconds, 1), "n_parameters": res.n_parameters,
                     "n_train_samples": res.n_train_samples, "alpha_last": res.alpha_last, "beta_last": res.beta_last}
            if args.export:
                from coiler.predictor.export import export_torchscript, make_metadata
                from coiler.predictor.train import load_checkpoint

                model, meta, c, info = load_checkpoint(res.checkpoint)
                entry["model"] = str(export_torchscript(model, make_metadata(model, meta, c.model_dump(), info), args.out / f"{name}.pt"))
            runs[name] = entry
    return {"data": str(args.data), "dataset_sha256": ds.sha256, "runs": runs}

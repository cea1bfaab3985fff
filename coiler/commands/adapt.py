"""`coiler adapt`: fine-tune a shipped predictor to a new fiber from a short recording (`coiler.predictor.adapt`).

    coiler collect --source rig --fiber F.yaml --no-randomize --seconds 30 --out D.h5
    coiler adapt --model coiler/models/pignn_fiber_0p6.pt --fiber F.yaml --data D.h5 --out mymodels/pignn_F.pt --json
    coiler trials --tasks my_task --models mymodels

Loss: data + physics with the NEW fiber's datasheet values (E, d, ρ from the fiber file) for a physics-informed start
(and ``--from-scratch``), data only for a no_physics start. A structured start (`coiler train --variants structured`)
first moves its rod to the recording — rest lengths from the data (so another length is taken from it), θ re-identified
by the training's L-BFGS fit — then fine-tunes its residual's decoder with the data loss. The label-free variant
(physics loss only) was measured and did not help — no validation improvement in 100 steps on 2 of 2 seeds of a 30 s
recording, so the start came back unchanged (docs/adaptation.md) — so it is not offered here (`coiler bench adapt
--starts pignn_physics_only` measures it). The recording's train split trains, its val split early-stops, its test split is the held-out part of the before/after
figures. The output is a TorchScript file with provenance (``metadata["adapt"]``: base model and sha256, fiber file and
sha256, data sha256, command, seed, steps) and an entry in its folder's manifest.json, so ``--models DIR`` picks it.
"""

from __future__ import annotations

import argparse
import math
import shlex

from coiler.core.checks import float_range, in_file, int_range, out_file, seed
from coiler.core.config import load_named, resolve_named
from coiler.core.schemas import FiberConfig
from coiler.predictor.dataset import read_dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", type=in_file, required=True, help="start model: a TorchScript predictor file (.pt): pignn, no_physics or structured")
    parser.add_argument("--fiber", required=True, help="the new fiber: a fiber config name or .yaml path (its E, d, ρ, L enter the physics loss)")
    parser.add_argument("--data", type=in_file, required=True, help="a recording of the new fiber (.h5, `coiler collect --seconds S`)")
    parser.add_argument("--out", type=out_file(".pt"), required=True, help="the adapted model (.pt); its folder's manifest.json gets its entry")
    parser.add_argument("--seconds-used", type=float_range(0.0, lo_open=True, unit="s"), default=None,
                        help="use only the first S seconds of the recording (re-split by trajectory)")
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument("--steps", type=int_range(1, 100_000), default=None, help="maximum gradient steps (default 300)")
    budget.add_argument("--epochs", type=int_range(1, 10_000), default=None,
                        help="maximum passes over the training windows (converted to steps at the batch size)")
    parser.add_argument("--batch-size", type=int_range(1, 4096), default=32, help="windows per step (default 32)")
    parser.add_argument("--lr", type=float_range(0.0, 1.0, lo_open=True), default=None,
                        help="Adam learning rate (default 1e-3)")
    parser.add_argument("--eval-every", type=int_range(1, 100_000), default=20, help="validate every N steps (default 20)")
    parser.add_argument("--warmup-steps", type=int_range(0, 100_000), default=20,
                        help="linear learning-rate warm-up over the first N steps (default 20)")
    parser.add_argument("--all-weights", action="store_true",
                        help="fine-tune every weight (default: only the decoder; from scratch trains all)")
    parser.add_argument("--seed", type=seed, default=0, help="fixes batch order, input noise and (--from-scratch) the initial weights")
    parser.add_argument("--from-scratch", action="store_true", help="train a fresh network of the start model's config instead")
    parser.add_argument("--other-length", action="store_true",
                        help="allow a start model trained on another fiber length (refused otherwise)")
    parser.add_argument("--no-manifest", action="store_true", help="do not write the entry into the output folder's manifest.json")


def _command(args: argparse.Namespace) -> str:
    """The command as recorded in the model's provenance, rebuilt from the parsed options (also in-process calls)."""
    parts = ["coiler", "adapt"]
    for key in ("model", "fiber", "data", "out", "seconds_used", "steps", "epochs", "batch_size", "lr", "eval_every",
                "warmup_steps", "seed"):
        value = getattr(args, key)
        if value is not None:
            parts += ["--" + key.replace("_", "-"), str(value)]
    for key in ("from_scratch", "other_length", "all_weights", "no_manifest"):
        if getattr(args, key):
            parts.append("--" + key.replace("_", "-"))
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor.adapt import AdaptSettings, adapt_model

    fiber_path = resolve_named("fibers", args.fiber)
    fiber = load_named(FiberConfig, "fibers", str(fiber_path))
    ds = read_dataset(args.data)
    settings = AdaptSettings(seed=args.seed, batch_size=args.batch_size, eval_every=args.eval_every,
                             warmup_steps=args.warmup_steps, trainable="all" if args.all_weights else "decoder")
    if args.lr is not None:
        settings.lr = settings.lr_scratch = args.lr
    if args.steps is not None:
        settings.steps = args.steps
    elif args.epochs is not None:  # passes over the training windows of the (possibly cut) recording
        settings.steps = args.epochs * max(1, math.ceil(ds.n_samples("train") / args.batch_size))
    fig, _ = adapt_model(args.model, fiber, fiber_path, ds, settings, from_scratch=args.from_scratch,
                         other_length=args.other_length, seconds_used=args.seconds_used,
                         out=args.out, command=_command(args), manifest=not args.no_manifest)
    return fig

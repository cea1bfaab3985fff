"""`coiler bench variants`: pignn, no_physics and structured side by side, mean ± std over seeds, per dataset.

Each ``--case NAME=DATA[:CONFIG[:FRACTION[:EVAL_DATA]]]`` trains every variant with every seed (one thread, no
progress output) on DATA's training split (FRACTION of its trajectories, config CONFIG, default ``default``) and
scores it on the test split of EVAL_DATA (default DATA; another fiber's data for the 'untrained fiber' case):
``err1_cm`` / ``err<H>_cm`` (H-step open-loop rollouts of the test windows, `coiler.predictor.evaluate.rollout_errors`)
and, for recordings (a config with ``val_metric: deform``), ``deform_l1_cm`` on whole test recordings. Checkpoints go
to ``<out>/<NAME>/<variant>_s<seed>.ckpt``; ``--reuse`` scores existing ones instead of training again (so cases can
be trained by parallel invocations and collected by one). Keys: ``datasets.<NAME>.<variant>.<figure>_mean`` / ``_std``
(sample std over seeds) and ``.._seeds``; ``comparisons.<NAME>.structured_minus_no_physics_err<H>_cm`` and whether
the difference exceeds the larger seed spread.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from coiler.core.checks import int_range, out_dir
from coiler.core.config import load_named
from coiler.core.errors import ConfigError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, windows

VARIANTS = ("pignn", "no_physics", "structured")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--case", action="append", required=True, metavar="NAME=DATA[:CONFIG[:FRACTION[:EVAL_DATA]]]",
                        help="a dataset to compare on (repeatable)")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma list of pignn, no_physics, structured")
    parser.add_argument("--seeds", default="0,1,2", help="comma list of seeds (>= 2 for a std)")
    parser.add_argument("--epochs", type=int_range(1, 100000), default=None, help="override every config's epochs (same for all variants)")
    parser.add_argument("--horizon", type=int_range(1, 100), default=10, help="rollout steps of errH_cm")
    parser.add_argument("--out", type=out_dir, default="runs/bench_variants", help="checkpoint folder (git-ignored runs/)")
    parser.add_argument("--reuse", action="store_true", help="score existing checkpoints instead of training again")
    parser.add_argument("--structure-fit", choices=["fit_then_joint", "joint", "fit_frozen"], default=None,
                        help="override model.structure.fit of the structured variant (θ identified first or not, trained or frozen)")


def _case(text: str) -> dict:
    name, sep, rest = text.partition("=")
    parts = rest.split(":") if sep else []
    if not name or not parts or not parts[0]:
        raise ConfigError(f"--case: expected NAME=DATA[:CONFIG[:FRACTION[:EVAL_DATA]]], got '{text}'")
    try:
        fraction = float(parts[2]) if len(parts) > 2 and parts[2] else 1.0
    except ValueError:
        raise ConfigError(f"--case {name}: FRACTION must be a number in (0, 1], got '{parts[2]}'") from None
    if not 0.0 < fraction <= 1.0:
        raise ConfigError(f"--case {name}: FRACTION must be in (0, 1], got {fraction}")
    for p in [parts[0]] + parts[3:4]:
        if not Path(p).is_file():
            raise ConfigError(f"--case {name}: dataset file '{p}' not found")
    return {"name": name, "data": parts[0], "config": parts[1] if len(parts) > 1 and parts[1] else "default",
            "fraction": fraction, "eval": parts[3] if len(parts) > 3 and parts[3] else parts[0]}


def _variant_config(cfg, variant: str, seed: int, fraction: float, epochs: int | None, fit: str | None = None):
    over = {"seed": seed, "data_fraction": fraction, "physics": cfg.training.physics.model_copy(update={"enabled": variant == "pignn"})}
    if epochs is not None:
        over["epochs"] = epochs
    structure = cfg.model.structure.model_copy(update={"enabled": variant == "structured", **({"fit": fit} if fit else {})})
    return cfg.model_copy(update={"training": cfg.training.model_copy(update=over),
                                  "model": cfg.model.model_copy(update={"structure": structure})})


def _score(model, meta, cfg, ds_eval, H: int) -> dict:
    from coiler.predictor.evaluate import deform_errors, rollout_errors

    m = cfg.model.history
    test = ds_eval.names("test")
    fig = rollout_errors(model, windows(ds_eval, test, m, horizon=H), meta.dt_s)
    out = {"err1_cm": fig["err1_cm"], f"err{H}_cm": fig[f"err{H}_cm"]}
    if cfg.training.val_metric == "deform":
        out["deform_l1_cm"] = deform_errors(model, ds_eval, test, m)["deform_l1_cm"]
    return out


def _stats(values: list[float]) -> tuple[float, float]:
    mean = float(np.mean(values))
    std = float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")
    return round(mean, 4), round(std, 4)


def run(args: argparse.Namespace) -> dict:
    import torch

    from coiler.predictor.train import load_checkpoint, train

    cases = [_case(c) for c in args.case]
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        raise ConfigError(f"--variants: unknown {', '.join(bad) or '(none)'} (expected {', '.join(VARIANTS)})")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds: expected comma-separated integers, got '{args.seeds}'") from None
    H = args.horizon
    torch.set_num_threads(1)
    result: dict = {"horizon": H, "seeds": seeds, "variants": variants, "epochs_override": args.epochs,
                    "structure_fit": args.structure_fit or "config",
                    "datasets": {}, "comparisons": {}, "cases": {}}
    for case in cases:
        cfg = load_named(PredictorConfig, "predictor", case["config"])
        ds = read_dataset(case["data"])
        ds_eval = ds if case["eval"] == case["data"] else read_dataset(case["eval"])
        folder = Path(args.out) / case["name"]
        per: dict = {}
        seconds: dict = {}
        for seed in seeds:  # seed-major: an interrupted run still has every variant for its first seeds
            for variant in variants:
                ckpt = folder / f"{variant}_s{seed}.ckpt"
                if not (args.reuse and ckpt.is_file()):
                    train(ds, _variant_config(cfg, variant, seed, case["fraction"], args.epochs, args.structure_fit), folder,
                          command="coiler bench variants", progress=False, name=f"{variant}_s{seed}")
                model, meta, run_cfg, info = load_checkpoint(ckpt)
                seconds.setdefault(variant, []).append(float(info.get("seconds", math.nan)))
                figs = _score(model, meta, run_cfg, ds_eval, H)
                for key, value in figs.items():
                    per.setdefault(variant, {}).setdefault(key, []).append(value)
                print(f"{case['name']} {variant} seed {seed}: " + ", ".join(f"{k} {v:.4f}" for k, v in figs.items())
                      + f" ({info.get('seconds', math.nan):.0f} s)", file=sys.stderr, flush=True)
        table = {}
        for variant, figs in per.items():
            row = {}
            for key, values in figs.items():
                row[f"{key}_mean"], row[f"{key}_std"] = _stats(values)
                row[f"{key}_seeds"] = [round(v, 4) for v in values]
            row["train_seconds_mean"] = round(float(np.mean(seconds.get(variant) or [math.nan])), 1)
            table[variant] = row
        result["datasets"][case["name"]] = table
        result["cases"][case["name"]] = {k: case[k] for k in ("data", "config", "fraction", "eval")} | {"dataset_sha256": ds.sha256}
        comp = {}
        keys = [f"err{H}_cm"] + (["deform_l1_cm"] if "deform_l1_cm_mean" in next(iter(table.values())) else [])
        for other in ("no_physics", "pignn"):
            if "structured" in table and other in table:
                for key in keys:
                    a, b = table["structured"], table[other]
                    diff = a[f"{key}_mean"] - b[f"{key}_mean"]
                    spread = max(a[f"{key}_std"], b[f"{key}_std"])
                    comp[f"structured_minus_{other}_{key}"] = round(diff, 4)
                    comp[f"structured_beats_{other}_{key}_beyond_spread"] = bool(diff < 0 and -diff > spread) if not math.isnan(spread) else None
        result["comparisons"][case["name"]] = comp
    return result

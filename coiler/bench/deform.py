"""`coiler bench deform`: every variant on the DEFORM cables, under the source's protocol, mean ± std over seeds.

Per cable k (``--dlos``, default 1..5) from ``--data-dir`` (default ``$COILER_DEFORM_DIR``; files
``dlo<k>_train.npz`` and, where the source's evaluation recordings are available, ``dlo<k>_eval.npz``):

- **Data, held out by recording.** The training recordings are imported at ``--rate-hz`` (10: the loop's rate;
  100: the source's) with the cable's fiber file (`configs/predictor/recorded_fibers/deform_dlo<k>.yaml`) and split
  by recording with the import's seeded split (seed 0, 70/15/15). With an eval file, its recordings are the test set
  (imported as a test split only, never trained or tuned on) and the seeded test part joins training (85/15
  train/val); without one, the seeded 15 % of the training recordings are the test set. Early stopping and every
  choice of the runs use the validation recordings only.
- **Variants.** ``structured`` (config ``--config``, default ``deform``), ``pignn`` and ``no_physics`` (config
  ``--network-config``, default ``deform_prior``: the shipped DEFORM networks' configs), each trained once per seed
  0..K−1 (``--seeds K``; the seed fixes weights, batches and noise, not the split); ``ridge`` (a linear one-step model
  fitted on the training split) and ``stay`` (no motion), which have no seed (std 0).
- **Score.** ``deform_l1_cm`` (`coiler.predictor.evaluate.deform_errors`): whole test recordings rolled out from their
  first m+1 states, the four end markers set from the recording at every step, the mean absolute error per
  coordinate over all markers and steps.

Keys: ``dlos.<k>.<variant>.deform_l1_cm_mean`` / ``_std`` (sample std over seeds) / ``_seeds``, ``train_seconds_mean``;
``dlos.<k>.test_set``; ``dlos.<k>.best_physics_beats_no_physics_beyond_spread``. Checkpoints under ``--out``
(``--reuse`` scores existing ones, ``--score-only`` never trains).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

from coiler.bench.variants import _variant_config
from coiler.core.checks import float_range, int_range, out_dir
from coiler.core.config import config_root, load_named
from coiler.core.errors import ConfigError, DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, split_names, windows, write_dataset
from coiler.predictor.recordings import convert, load_fiber, load_positions, parse_nodes

VARIANTS = ("structured", "pignn", "no_physics", "ridge", "stay")
TRAINED = ("structured", "pignn", "no_physics")
DRIVEN = "0,1,-2,-1"  # the two markers on each held end (the source's four boundary markers)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dlos", default="1,2,3,4,5", help="comma list of cables 1..5")
    parser.add_argument("--rate-hz", type=float_range(0.0, lo_open=True, unit="Hz"), default=10.0,
                        help="model rate: 10 (the loop's) or 100 (the source's)")
    parser.add_argument("--seeds", type=int_range(1, 100), default=2, help="K: seeds 0..K-1 of every trained variant")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma list of " + ", ".join(VARIANTS))
    parser.add_argument("--epochs", type=int_range(1, 100000), default=None, help="override every config's epochs")
    parser.add_argument("--config", default="deform", help="predictor config of the structured variant")
    parser.add_argument("--network-config", default="deform_prior", help="predictor config of pignn and no_physics")
    parser.add_argument("--rod-rate-hz", type=float_range(0.0, unit="Hz"), default=None,
                        help="override model.structure.rod_rate_hz of the structured variant (0: one rod step per model step)")
    parser.add_argument("--data-dir", type=Path, default=None, help="folder of dlo<k>_<split>.npz (default $COILER_DEFORM_DIR)")
    parser.add_argument("--out", type=out_dir, default="runs/bench_deform", help="datasets and checkpoints (git-ignored runs/)")
    parser.add_argument("--seed-offset", type=int_range(0, 100000), default=0, help="seeds S..S+K-1 instead of 0..K-1 (parallel runs)")
    parser.add_argument("--reuse", action="store_true", help="score existing checkpoints instead of training again")
    parser.add_argument("--score-only", action="store_true",
                        help="never train: score the checkpoints that exist (a seed without one is left out and counted)")


def _dlos(text: str) -> list[int]:
    try:
        dlos = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--dlos: expected comma-separated cable numbers 1..5, got '{text}'") from None
    if not dlos or any(not 1 <= k <= 5 for k in dlos) or len(set(dlos)) != len(dlos):
        raise ConfigError(f"--dlos: expected distinct cable numbers 1..5, got '{text}'")
    return dlos


def _data_dir(arg: Path | None) -> Path:
    folder = arg or (Path(os.environ["COILER_DEFORM_DIR"]) if os.environ.get("COILER_DEFORM_DIR") else None)
    if folder is None:
        raise ConfigError("--data-dir: not given and COILER_DEFORM_DIR is not set (the folder of dlo<k>_train.npz)")
    if not folder.is_dir():
        raise ConfigError(f"--data-dir {folder}: not a folder")
    return folder


def _write(path: Path, meta, trajs, split) -> Path:
    """write_dataset through a temporary file and a rename: benches of other variants may read the same file."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.h5")
    write_dataset(tmp, meta, trajs, split)
    os.replace(tmp, path)
    return path


def import_cable(folder: Path, k: int, rate_hz: float, out: Path) -> tuple[Path, Path, str]:
    """(training dataset with train/val[/test] splits, test dataset, what the test set is) for cable k (module doc)."""
    train_npz, eval_npz = folder / f"dlo{k}_train.npz", folder / f"dlo{k}_eval.npz"
    if not train_npz.is_file():
        raise DataError(f"{train_npz}: not found (--data-dir needs dlo{k}_train.npz)")
    fiber = load_fiber(config_root() / "predictor" / "recorded_fibers" / f"deform_dlo{k}.yaml").as_dict()
    out.mkdir(parents=True, exist_ok=True)
    x, rate, ids = load_positions(train_npz)
    driven = parse_nodes(DRIVEN, x.shape[2], "--driven")
    meta, trajs, _ = convert(x, rate, ids, driven, where=str(train_npz), rate_hz_out=rate_hz, fiber=dict(fiber),
                             name=f"deform_dlo{k}", split="train", command=f"coiler bench deform (dlo{k}, {rate_hz:g} Hz)")
    split = split_names(list(trajs), 0)
    if eval_npz.is_file():  # the source's evaluation recordings are the test set: training gets the seeded test part
        split = {"train": sorted(split["train"] + split["test"]), "val": split["val"], "test": []}
    train_path = _write(out / f"dlo{k}_train.h5", meta, trajs, split)
    if not eval_npz.is_file():
        return train_path, train_path, f"held-out training recordings ({len(split['test'])}; no {eval_npz.name})"
    xe, rate_e, ids_e = load_positions(eval_npz)
    emeta, etrajs, esplit = convert(xe, rate_e, ids_e, driven, where=str(eval_npz), rate_hz_out=rate_hz, fiber=dict(fiber),
                                    name=f"deform_dlo{k}", split="test", command=f"coiler bench deform (dlo{k} eval)")
    test_path = _write(out / f"dlo{k}_test.h5", emeta, etrajs, esplit)
    return train_path, test_path, f"the source's eval recordings ({len(etrajs)})"


def baselines(ds_train, ds_test) -> dict[str, float]:
    """deform_l1_cm of ``stay`` and of ``ridge`` (fitted on the training split) on the test recordings."""
    from coiler.predictor.baselines import Ridge, Stay
    from coiler.predictor.evaluate import deform_errors

    meta, names = ds_test.meta, ds_test.names("test")
    tw = windows(ds_train, ds_train.names("train"), 2, horizon=1)
    ridge = Ridge.fit(tw.history, tw.controls[:, 0], tw.future[:, 0], ds_train.meta.driven_nodes[0], ds_train.meta.dt_s)
    return {"stay": deform_errors(Stay(meta.N, meta.d, meta.n_u), ds_test, names, 2)["deform_l1_cm"],
            "ridge": deform_errors(ridge, ds_test, names, 2)["deform_l1_cm"]}


def _stats(values: list[float]) -> dict:
    std = float(np.std(values, ddof=1)) if len(values) > 1 else (0.0 if values else math.nan)
    return {"deform_l1_cm_mean": round(float(np.mean(values)), 4), "deform_l1_cm_std": round(std, 4),
            "deform_l1_cm_seeds": [round(v, 4) for v in values]}


def run(args: argparse.Namespace) -> dict:
    import torch

    from coiler.predictor.evaluate import deform_errors
    from coiler.predictor.train import load_checkpoint, train

    dlos = _dlos(args.dlos)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        raise ConfigError(f"--variants: unknown {', '.join(bad) or '(none)'} (expected {', '.join(VARIANTS)})")
    folder = _data_dir(args.data_dir)
    cfgs = {"structured": load_named(PredictorConfig, "predictor", args.config)}
    if args.rod_rate_hz is not None:
        c = cfgs["structured"]
        cfgs["structured"] = c.model_copy(update={"model": c.model.model_copy(update={
            "structure": c.model.structure.model_copy(update={"rod_rate_hz": args.rod_rate_hz})})})
    cfgs["pignn"] = cfgs["no_physics"] = load_named(PredictorConfig, "predictor", args.network_config)
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    torch.set_num_threads(1)
    result: dict = {"rate_hz": args.rate_hz, "seeds": seeds, "variants": variants, "epochs_override": args.epochs,
                    "config": args.config, "network_config": args.network_config, "rod_rate_hz": args.rod_rate_hz,
                    "protocol": "deform (whole recordings, end markers from the recording, L1 per coordinate)", "dlos": {}}
    for k in dlos:
        cable_out = Path(args.out) / f"{args.rate_hz:g}hz" / f"dlo{k}"
        train_path, test_path, test_set = import_cable(folder, k, args.rate_hz, cable_out)
        ds = read_dataset(train_path)
        ds_test = read_dataset(test_path)
        row: dict = {"test_set": test_set, "recordings": {p: len(ds.names(p)) for p in ("train", "val")} | {"test": len(ds_test.names("test"))}}
        if ds_test.path == ds.path and not ds.names("test"):
            raise DataError(f"dlo{k}: no test recordings")
        base = baselines(ds, ds_test) if {"ridge", "stay"} & set(variants) else {}
        for variant in (v for v in variants if v in base):
            row[variant] = _stats([base[variant]])
        for variant in (v for v in variants if v in TRAINED):
            values, seconds = [], []
            for seed in seeds:
                name = f"{variant}_s{seed}"
                ckpt = cable_out / f"{name}.ckpt"
                if args.score_only and not ckpt.is_file():
                    continue
                if not ((args.reuse or args.score_only) and ckpt.is_file()):
                    train(ds, _variant_config(cfgs[variant], variant, seed, 1.0, args.epochs), cable_out,
                          command="coiler bench deform", progress=False, name=name)
                model, meta, run_cfg, info = load_checkpoint(ckpt)
                score = deform_errors(model, ds_test, ds_test.names("test"), run_cfg.model.history)["deform_l1_cm"]
                values.append(score)
                seconds.append(float(info.get("seconds", math.nan)))
                print(f"dlo{k} {args.rate_hz:g} Hz {variant} seed {seed}: deform_l1 {score:.4f} cm, val {info.get('best_val_cm', math.nan):.4f} "
                      f"(epoch {info.get('best_epoch')}, {info.get('seconds', math.nan):.0f} s)", file=sys.stderr, flush=True)
            if not values:
                row[variant] = {"n_seeds": 0}
                continue
            row[variant] = _stats(values) | {"train_seconds_mean": round(float(np.mean(seconds)), 1), "n_seeds": len(values)}
        multi = {v for v in TRAINED if row.get(v, {}).get("n_seeds", 0) > 1}  # a spread needs two seeds
        phys = [v for v in ("structured", "pignn") if v in multi]
        if "no_physics" in multi and phys:
            best = min(phys, key=lambda v: row[v]["deform_l1_cm_mean"])
            a, b = row[best], row["no_physics"]
            gap = b["deform_l1_cm_mean"] - a["deform_l1_cm_mean"]
            row["best_physics_variant"] = best
            row["best_physics_beats_no_physics_beyond_spread"] = bool(gap > max(a["deform_l1_cm_std"], b["deform_l1_cm_std"]))
        result["dlos"][str(k)] = row
    return result

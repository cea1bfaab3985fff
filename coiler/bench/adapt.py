"""`coiler bench adapt`: how well the predictors adapt to untrained fibers from S seconds of data (issue 15).

Per fiber (default the three untrained planar fibers of configs/fibers: fiber_0p6_stiff, fiber_0p6_soft, fiber_0p8):
- one held-out recording (``--holdout-seconds``, its own seed, every trajectory): every model of that fiber — adapted,
  unadapted, reference — is scored on the SAME windows: the 10-step open-loop error (`coiler.predictor.evaluate`);
- per seed k and S in ``--seconds`` (> 0): a fresh S-second recording (`coiler collect --seconds S` layout, seed
  1000·S + k, the fiber as it is: no randomisation, through perception), then `coiler.predictor.adapt.adapt_model` from
  each start: ``pignn`` / ``no_physics`` (the shipped model of the cell whose length is nearest; a start of another
  length is adapted with ``other_length``, e.g. 0.8 m from the 1.0 m models), ``scratch`` (a fresh network of the pignn
  config), ``pignn_physics_only`` (the pignn adapted label-free, `adapt_model(physics_only=True)`; not in the default
  grid), ``pignn_data_only`` (the pignn fine-tuned with the data loss alone, `adapt_model(data_only=True)`: separates
  the start's weights from the physics term during adaptation; not in the default grid), ``structured`` (the models
  folder's structured file: its rod moved to the recording's rest lengths, θ re-identified, then its residual's
  decoder fine-tuned; not in the default grid: no planar structured model ships). The recording's train and test
  splits train, its val split early-stops (the held-out recording is the test); the seed also fixes batch order and
  noise. S = 0 is the start model unadapted (no row for scratch);
- the reference: a pignn trained on ``--reference-samples`` (10 000: the paper's size) of that fiber
  (``--reference build``, cached), or a given file (``--reference PATH``, one fiber), or none; ``ratio_to_reference``
  = adapted err10 mean / the reference's at 30 s (the aim: pignn ≤ 1.2).
Figures: ``fibers.<name>.<start>.<seconds>.err10_cm_mean`` / ``_std`` (population std over seeds), ``err1_cm_mean``,
``n_seeds``; ``fibers.<name>.reference``; ``fibers.<name>.ratio_to_reference.<start>``.
Everything collected or computed goes under ``--out`` (recordings, results per job as JSON under results/steps<N>/, the
reference), so a re-run with more seeds or starts only computes what is missing. ``--out``/models/<fiber>/ gets the seed-0 models adapted with
30 s (pignn, no_physics, structured) and a manifest, for ``coiler trials --tasks adapt_<fiber> --models DIR`` (closed loop).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from coiler.core.checks import float_range, int_range, out_dir, seed
from coiler.core.config import load_named, resolve_named
from coiler.core.errors import ConfigError, DataError
from coiler.core.schemas import FiberConfig
from coiler.parallel import Runner
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, windows, write_dataset
from coiler.predictor.fkm import fit_fkm, save_fkm
from coiler.predictor.manifest import entry_cell, read_manifest, write_manifest_entry
from coiler.predictor.rig_collect import collect_rig

DEFAULT_FIBERS = "fiber_0p6_stiff,fiber_0p6_soft,fiber_0p8"
STARTS = ("pignn", "no_physics", "scratch", "pignn_physics_only", "pignn_data_only", "structured")  # the last three: not in the default grid
START_VARIANT = {"no_physics": "no_physics", "structured": "structured"}  # the others start from the pignn file
DEFAULT_STARTS = "pignn,no_physics,scratch"
CLOSED_LOOP_SECONDS = 30.0


def _csv(kind):
    def parse(text: str):
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError("expected a comma-separated list")
        return [kind(t) for t in items]
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fibers", type=_csv(str), default=DEFAULT_FIBERS.split(","), help=f"fiber names or paths (default {DEFAULT_FIBERS})")
    parser.add_argument("--seconds", type=_csv(float), default=[0.0, 10.0, 30.0, 100.0], help="seconds of data (default 0,10,30,100)")
    parser.add_argument("--seeds", type=int_range(1, 1000), default=5, help="seeds per cell of the grid (0..K-1, default 5)")
    parser.add_argument("--starts", type=_csv(str), default=DEFAULT_STARTS.split(","),
                        help=f"starts (default {DEFAULT_STARTS}; also pignn_physics_only: the pignn adapted label-free; "
                             f"pignn_data_only: the pignn fine-tuned with the data loss alone; "
                             f"structured: the folder's structured model, rod re-identified)")
    parser.add_argument("--workers", type=int_range(1, 64), default=1, help="processes for the recordings and the adaptations")
    parser.add_argument("--out", type=out_dir, default="runs/bench_adapt", help="cache folder (recordings, results, reference)")
    parser.add_argument("--steps", type=int_range(1, 100_000), default=300, help="maximum adaptation steps (default 300)")
    parser.add_argument("--holdout-seconds", type=float_range(5.0, 10_000.0), default=60.0, help="held-out recording per fiber (s)")
    parser.add_argument("--holdout-seed", type=seed, default=999, help="seed of the held-out recordings")
    parser.add_argument("--perception", choices=["camera", "noise"], default="camera", help="rig keypoints (as `coiler collect`)")
    parser.add_argument("--reference", default="build", help="build (train one per fiber, cached), none, or a model file (one fiber)")
    parser.add_argument("--reference-samples", type=int_range(100, 1_000_000), default=10000, help="samples of the built reference")
    parser.add_argument("--models", type=Path, default=None, help="folder of the start models (default: the shipped coiler/models)")


# ------------------------------------------------------------------------------------------ jobs (module level: pickled)
def _collect_job(job: dict) -> dict:
    """Record one rig dataset (the `coiler collect` path); returns its summary."""
    fiber = load_named(FiberConfig, "fibers", job["fiber_path"])
    meta, trajs = collect_rig(fiber, job["n_traj"], job["traj_len"], seed=job["seed"], randomize=False,
                              command=job["command"], perception=job["perception"], progress=False, workers=1)
    path = Path(job["path"])
    tmp = path.with_suffix(".part.h5")
    write_dataset(tmp, meta, trajs)
    tmp.replace(path)
    ds = read_dataset(path)
    return {"path": str(path), "samples": ds.n_samples(), "sha256": ds.sha256}


def _adapt_job(job: dict) -> dict:
    """One cell of the grid: adapt (or, S = 0, evaluate) a start on a recording, score on the held-out windows."""
    import torch

    from coiler.predictor.adapt import VAL_HORIZON, AdaptSettings, adapt_model, held_out_figures, load_trainable

    torch.set_num_threads(1)
    fiber = load_named(FiberConfig, "fibers", job["fiber_path"])
    ho = read_dataset(job["holdout"])
    if job["seconds"] == 0:
        model, md = load_trainable(job["start_model"])
        hw = windows(ho, ho.names("all"), model.m, horizon=VAL_HORIZON)
        fig = held_out_figures(model, hw, ho.meta.dt_s)
        return {"err1_cm": fig["err1_cm"], "err10_cm": fig["err10_cm"], "n_windows": fig["n_windows"], "steps": 0}
    ds = read_dataset(job["data"])
    model, _ = load_trainable(job["start_model"])
    hw = windows(ho, ho.names("all"), model.m, horizon=VAL_HORIZON)
    settings = AdaptSettings(steps=job["steps"], seed=job["seed"])
    fig, _ = adapt_model(Path(job["start_model"]), fiber, Path(job["fiber_path"]), ds, settings,
                         from_scratch=job["start"] == "scratch", physics_only=job["start"] == "pignn_physics_only",
                         data_only=job["start"] == "pignn_data_only",
                         other_length=True, holdout=hw,
                         train_parts=("train", "test"), val_parts=("val",),
                         out=Path(job["export"]) if job.get("export") else None, command=job["command"], manifest=False)
    return {"err1_cm": fig["err1_cm_after"], "err10_cm": fig["err10_cm_after"], "n_windows": fig["holdout_windows"],
            "steps": fig["steps"], "best_step": fig["best_step"], "adapt_wall_s": fig["adapt_wall_s"],
            "train_windows": fig["train_windows"], "val_windows": fig["val_windows"], "export": job.get("export"),
            "kept": fig["kept"], **({"refit": fig["refit"]} if "refit" in fig else {})}


def _reference_job(job: dict) -> dict:
    """Train the reference pignn on the big recording with the shipped models' config; export it; score on the holdout."""
    from coiler.predictor.adapt import VAL_HORIZON, held_out_figures
    from coiler.predictor.export import export_torchscript, make_metadata
    from coiler.predictor.train import load_checkpoint, train

    ds = read_dataset(job["data"])
    cfg = load_named(PredictorConfig, "predictor", "default")
    out = Path(job["dir"])
    res = train(ds, cfg, out, command=job["command"], progress=False, name="pignn")
    model, meta, cfg2, info = load_checkpoint(res.checkpoint)
    export_torchscript(model, make_metadata(model, meta, cfg2.model_dump(), info), out / "pignn.pt")
    ho = read_dataset(job["holdout"])
    fig = held_out_figures(model, windows(ho, ho.names("all"), model.m, horizon=VAL_HORIZON), ho.meta.dt_s)
    return {"path": str(out / "pignn.pt"), "err1_cm": fig["err1_cm"], "err10_cm": fig["err10_cm"],
            "train_samples": res.n_train_samples, "train_s": round(res.seconds, 1), "best_epoch": res.best_epoch}


def _dispatch(job: dict) -> dict:
    return _reference_job(job) if job.get("kind") == "reference" else _adapt_job(job)


# ------------------------------------------------------------------------------------------ helpers
def _start_model(folder: Path, variant: str, length_m: float) -> Path:
    """The models folder's file of ``variant`` for the planar cell whose training length is nearest (by ratio)."""
    entries = read_manifest(folder)
    if entries is None:
        raise DataError(f"{folder}: no manifest.json (a models folder needs one)")
    fits = [(abs(math.log(float(e["length_m"]) / length_m)), name) for name, e in entries.items()
            if e.get("variant") == variant and e.get("kind") == "torchscript" and entry_cell(e) == "planar_one_arm"
            and isinstance(e.get("length_m"), (int, float))]
    if not fits:
        raise DataError(f"{folder}: no {variant} model of the planar cell")
    return folder / min(fits)[1]


def _fit_fkm_beside(folder: Path, data: Path) -> None:
    """The FKM baseline's constant Jacobian fitted to the same 30 s recording, next to the adapted models (so every
    controller of `coiler trials --models DIR` finds a model of the fiber's length)."""
    ds = read_dataset(data)
    name = f"fkm_{ds.meta.fiber.get('name', 'fiber')}.npz"
    if (folder / name).is_file():
        return
    J, n, _ = fit_fkm(ds)
    meta = {"N": ds.meta.N, "d": ds.meta.d, "n_u": ds.meta.n_u, "dt_s": ds.meta.dt_s, "fiber": ds.meta.fiber,
            "control_layout": list(ds.meta.control_layout), "data_sha256": ds.sha256, "samples": n,
            "command": f"coiler bench adapt (fkm fitted to {data.name})"}
    write_manifest_entry(save_fkm(folder / name, J, meta))


def _run_jobs(fn, jobs: list[dict], workers: int) -> list:
    out: list = [None] * len(jobs)
    with Runner(min(workers, max(1, len(jobs)))) as runner:
        for i, res in runner.run(fn, jobs):
            out[i] = res
            cache = jobs[i].get("cache")
            if cache:
                Path(cache).parent.mkdir(parents=True, exist_ok=True)
                Path(cache).write_text(json.dumps(res, indent=1))
    return out


def _tag(seconds: float) -> str:
    return f"{seconds:g}"


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor.adapt import short_recording_layout
    from coiler.predictor.export import MODELS_DIR

    t0 = time.perf_counter()
    for s in args.starts:
        if s not in STARTS:
            raise ConfigError(f"--starts: unknown start '{s}' (expected some of {', '.join(STARTS)})")
    if any(s < 0 for s in args.seconds):
        raise ConfigError("--seconds: expected values >= 0")
    ref_path = None
    if args.reference not in ("build", "none"):
        ref_path = Path(args.reference)
        if not ref_path.is_file():
            raise ConfigError(f"--reference: {ref_path}: file not found (expected build, none or a model file)")
        if len(args.fibers) != 1:
            raise ConfigError("--reference PATH: one model file is the reference of one fiber (give one --fibers)")
    models = Path(args.models) if args.models is not None else MODELS_DIR
    out = Path(args.out)
    fibers = {}
    for name in args.fibers:
        fp = resolve_named("fibers", name)
        fibers[name] = (fp, load_named(FiberConfig, "fibers", str(fp)))
    seeds = list(range(args.seeds))
    command = "coiler bench adapt"

    # 1. recordings (cached): held-out, one per (S > 0, seed), the reference's
    collect, paths = [], {}
    for name, (fp, fiber) in fibers.items():
        folder = out / "data" / fiber.name
        folder.mkdir(parents=True, exist_ok=True)
        wanted = [("holdout", args.holdout_seconds, args.holdout_seed)]
        wanted += [(f"s{_tag(s)}_k{k}", s, int(1000 * s) + k) for s in args.seconds if s > 0 for k in seeds]
        for key, secs, sd in wanted:
            n_traj, traj_len = short_recording_layout(secs)
            path = folder / f"{key}.h5"
            paths[(name, key)] = path
            if not path.is_file():
                collect.append({"fiber_path": str(fp), "n_traj": n_traj, "traj_len": traj_len, "seed": sd, "path": str(path),
                                "perception": args.perception, "command": f"{command} (recording {key}, seed {sd})"})
        if args.reference == "build":
            path = out / "reference" / fiber.name / "data.h5"
            path.parent.mkdir(parents=True, exist_ok=True)
            paths[(name, "reference")] = path
            if not path.is_file():
                collect.append({"fiber_path": str(fp), "n_traj": math.ceil(args.reference_samples / 100), "traj_len": 100,
                                "seed": 77, "path": str(path), "perception": args.perception,
                                "command": f"{command} (reference recording, seed 77)"})
    _run_jobs(_collect_job, collect, args.workers)

    # 2. reference models (cached) + 3. the grid (cached per job)
    jobs, refs = [], []
    for name, (fp, fiber) in fibers.items():
        ho = paths[(name, "holdout")]
        if args.reference == "build":
            d = out / "reference" / fiber.name
            refs.append({"data": str(paths[(name, "reference")]), "dir": str(d), "holdout": str(ho),
                         "command": f"{command} (reference for {fiber.name})", "cache": str(d / "result.json"), "fiber": name})
        for start in args.starts:
            variant = START_VARIANT.get(start, "pignn")
            sm = _start_model(models, variant, fiber.length_m)
            for s in args.seconds:
                if s == 0 and start == "scratch":
                    continue
                for k in (seeds if s > 0 else [0]):
                    cache = out / "results" / f"steps{args.steps}" / fiber.name / start / f"s{_tag(s)}_k{k}.json"
                    export = None
                    if s == CLOSED_LOOP_SECONDS and k == 0 and start in ("pignn", "no_physics", "structured"):
                        export = str(out / "models" / fiber.name / f"{variant}_{fiber.name}.pt")
                        if not Path(export).is_file():
                            cache.unlink(missing_ok=True)
                    jobs.append({"fiber": name, "fiber_path": str(fp), "start": start, "start_model": str(sm), "seconds": s,
                                 "seed": k, "data": str(paths[(name, f"s{_tag(s)}_k{k}")]) if s > 0 else None,
                                 "holdout": str(ho), "steps": args.steps, "cache": str(cache), "export": export,
                                 "command": f"{command} --steps {args.steps} (fiber {fiber.name}, start {start}, {s:g} s, seed {k})"})
    todo_refs = [dict(j, kind="reference") for j in refs if not Path(j["cache"]).is_file()]
    todo = [dict(j, kind="adapt") for j in jobs if not Path(j["cache"]).is_file()]
    _run_jobs(_dispatch, todo_refs + todo, args.workers)  # the long reference trainings first, beside the grid
    for j in jobs:  # manifests of the closed-loop models folders, written here (not by parallel workers)
        if j.get("export") and Path(j["export"]).is_file():
            write_manifest_entry(Path(j["export"]))
            _fit_fkm_beside(Path(j["export"]).parent, paths[(j["fiber"], f"s{_tag(CLOSED_LOOP_SECONDS)}_k0")])

    # 4. figures
    result: dict = {"fibers": {}}
    for name, (fp, fiber) in fibers.items():
        block: dict = {"fiber_file": str(fp), "holdout": str(paths[(name, "holdout")]), "start_models": {}}
        for start in args.starts:
            variant = START_VARIANT.get(start, "pignn")
            block["start_models"][start] = _start_model(models, variant, fiber.length_m).name
            rows = {}
            for s in args.seconds:
                cells = [json.loads(Path(j["cache"]).read_text()) for j in jobs
                         if j["fiber"] == name and j["start"] == start and j["seconds"] == s]
                if not cells:
                    continue
                e10 = np.array([c["err10_cm"] for c in cells])
                e1 = np.array([c["err1_cm"] for c in cells])
                rows[_tag(s)] = {"err10_cm_mean": round(float(e10.mean()), 4), "err10_cm_std": round(float(e10.std()), 4),
                                 "err1_cm_mean": round(float(e1.mean()), 4), "err1_cm_std": round(float(e1.std()), 4),
                                 "n_seeds": len(cells), "err10_cm": [round(float(v), 4) for v in e10],
                                 "steps_mean": round(float(np.mean([c["steps"] for c in cells])), 1)}
            block[start] = rows
        ref = None
        if args.reference == "build":
            ref = json.loads((out / "reference" / fiber.name / "result.json").read_text())
        elif ref_path is not None:
            ref = _adapt_job({"fiber_path": str(fp), "holdout": str(paths[(name, "holdout")]), "seconds": 0,
                              "start_model": str(ref_path)})
            ref["path"] = str(ref_path)
        if ref is not None:
            block["reference"] = ref
            thirty = _tag(CLOSED_LOOP_SECONDS)
            block["ratio_to_reference"] = {st: round(block[st][thirty]["err10_cm_mean"] / ref["err10_cm"], 4)
                                           for st in args.starts if thirty in block.get(st, {})}
        models_dir = out / "models" / fiber.name
        if (models_dir / "manifest.json").is_file():
            block["models_dir"] = str(models_dir)
        result["fibers"][fiber.name] = block
    result.update(seeds=args.seeds, steps=args.steps, perception=args.perception, holdout_seconds=args.holdout_seconds,
                  jobs_run=len(todo), jobs_cached=len(jobs) - len(todo), wall_s=round(time.perf_counter() - t0, 1))
    return result

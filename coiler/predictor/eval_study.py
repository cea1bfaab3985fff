"""The `coiler eval-model` study: 1-step and H-step rollout errors on a dataset's test split (paper §5.1, eq 17).

Predictors: ``pignn`` and ``no_physics`` (model files or checkpoints; by default the shipped models of the
dataset's fiber), and the trivial ``stay`` and ``constant_velocity``. Optional: ``--fractions-dir`` (models
``pignn_f<frac>`` / ``no_physics_f<frac>`` from ``coiler train --fractions``) and ``--untrained-data`` (a
dataset of another fiber: other stiffness, friction, length). Errors in cm (mean keypoint distance) and
E_p in cm² (sum of squared keypoint distances, eq 17), against the ground-truth keypoints.

``--protocol deform --model M.pt`` evaluates like the source of the real recordings (DEFORM, Chen et al. 2024): each
whole test recording is rolled out from its first m+1 states at the model's (the dataset's) rate with the driven
markers set from the recording at every step, and ``deform_l1_cm`` is the mean absolute error per coordinate over all
markers and all predicted steps (`coiler.predictor.evaluate.deform_errors`); ``err1_cm`` and ``err<H>_cm`` are the
window figures as above, ``stay_deform_l1_cm`` the same protocol for a model that predicts no motion and
``ridge_deform_l1_cm`` for a linear one-step model fitted on the train split (`coiler.predictor.baselines.Ridge`).
"""

from __future__ import annotations

import re
from pathlib import Path

from coiler.core.errors import DataError
from coiler.predictor.baselines import ConstantVelocity, Ridge, Stay
from coiler.predictor.dataset import read_dataset, windows
from coiler.predictor.evaluate import deform_errors, rollout_errors
from coiler.predictor.export import default_model_path, load_predictor
from coiler.predictor.manifest import MODELS_DIR, cell_name, select
from coiler.predictor.train import load_checkpoint

LENGTH_REL_TOL = 0.05  # a model fits a dataset's fiber if their lengths differ by at most 5 % (keypoint spacing)


def load_any(path: Path):
    """A batched predictor from a TorchScript .pt or a training .ckpt."""
    if path.suffix == ".ckpt":
        model, meta, _, _ = load_checkpoint(path)
        return model, {"N": meta.N, "d": meta.d, "dt_s": meta.dt_s, "m": model.m, "n_u": meta.n_u, "fiber": dict(meta.fiber),
                       "physics_loss": None}
    p = load_predictor(path)
    return p, {"N": p.N, "d": p.d, "dt_s": p.dt_s, "m": p.m, "n_u": int(p.metadata.get("n_u", -1)),
               "fiber": dict(p.metadata.get("fiber") or {}), "physics_loss": p.metadata.get("physics_loss")}


def check_fits(path: Path, md: dict, ds, check_length: bool = True) -> None:
    """The model's layout (N, d, dt) must match the dataset's; its fiber length too unless ``check_length`` is off
    (the 'untrained fiber' study evaluates on another length on purpose)."""
    for key in ("N", "d"):
        if md[key] != getattr(ds.meta, key):
            raise DataError(f"{path}: model has {key} = {md[key]} but dataset {ds.path} has {key} = {getattr(ds.meta, key)}")
    if abs(md["dt_s"] - ds.meta.dt_s) > 1e-9:
        raise DataError(f"{path}: model has dt_s = {md['dt_s']} but dataset {ds.path} has dt_s = {ds.meta.dt_s}")
    model_len, data_len = md["fiber"].get("length_m"), ds.meta.fiber.get("length_m")
    if not check_length or model_len is None or data_len is None:
        return  # a recording without a fiber description: nothing to compare
    if abs(float(model_len) - float(data_len)) > LENGTH_REL_TOL * float(data_len):
        raise DataError(f"{path}: model was trained on a {float(model_len):.2f} m fiber ('{md['fiber'].get('name', '?')}'), "
                        f"dataset {ds.path} is of a {float(data_len):.2f} m fiber ('{ds.meta.fiber.get('name', '?')}')")


def _figures(fig: dict, H: int) -> dict:
    return {"err1_cm": round(fig["err1_cm"], 4), f"err{H}_cm": round(fig[f"err{H}_cm"], 4), "Ep1_cm2": round(fig["Ep1_cm2"], 4),
            f"Ep{H}_cm2": round(fig[f"Ep{H}_cm2"], 4)}


def evaluate_all(ds, models: dict, H: int, baselines: bool = True) -> dict:
    m_max = max([md["m"] for _, md in models.values()] + [1])
    win = windows(ds, ds.names("test"), m_max, horizon=H)
    if len(win) == 0:
        raise DataError(f"{ds.path}: test split has no windows of {m_max + 1 + H} samples")
    out = {}
    for name, (model, md) in models.items():
        out[name] = _figures(rollout_errors(model, win, ds.meta.dt_s, m=md["m"]), H)
    if baselines:
        meta = ds.meta
        out["stay"] = _figures(rollout_errors(Stay(meta.N, meta.d, meta.n_u), win, meta.dt_s), H)
        out["constant_velocity"] = _figures(rollout_errors(ConstantVelocity(meta.N, meta.d, meta.n_u, meta.dt_s), win, meta.dt_s), H)
    return out


def evaluate_deform(data: Path, model_path: Path, H: int) -> dict:
    """The DEFORM protocol (see the module docstring) of the model at ``model_path`` on the dataset ``data``; ``H``:
    the window figures' horizon."""
    ds = read_dataset(data)
    names = ds.names("test")
    if not names:
        raise DataError(f"{ds.path}: the test split is empty (import the held-out recordings with --split test)")
    model, md = load_any(Path(model_path))
    check_fits(Path(model_path), md, ds)
    if md["n_u"] not in (-1, ds.meta.n_u):
        raise DataError(f"{model_path}: model has n_u = {md['n_u']} but dataset {ds.path} has n_u = {ds.meta.n_u}")
    fig = deform_errors(model, ds, names, md["m"])
    stay = deform_errors(Stay(ds.meta.N, ds.meta.d, ds.meta.n_u), ds, names, md["m"])
    tw = windows(ds, ds.names("train"), 2, horizon=1)
    ridge = deform_errors(Ridge.fit(tw.history, tw.controls[:, 0], tw.future[:, 0], ds.meta.driven_nodes[0], ds.meta.dt_s),
                          ds, names, 2)["deform_l1_cm"] if len(tw) else None
    win = evaluate_all(ds, {"model": (model, md)}, H, baselines=False)["model"]
    return {"data": str(ds.path), "dataset_sha256": ds.sha256, "model": str(model_path), "protocol": "deform",
            "physics_loss": md["physics_loss"], "dt_s": ds.meta.dt_s, "n_recordings": fig["n_recordings"],
            "deform_l1_cm": round(fig["deform_l1_cm"], 4), "err1_cm": win["err1_cm"], f"err{H}_cm": win[f"err{H}_cm"],
            "stay_deform_l1_cm": round(stay["deform_l1_cm"], 4),
            "ridge_deform_l1_cm": None if ridge is None else round(ridge, 4), "per_recording_deform_l1_cm": fig["per_recording_cm"]}


def default_model(ds, fiber_name: str, variant: str) -> Path:
    """The shipped model for the dataset: the two-arm cell's from the models manifest (by cell and fiber length), else
    coiler/models/<variant>_<fiber>.pt."""
    meta = ds.meta
    if cell_name(meta.d, meta.n_u, list(meta.control_layout), meta.N) == "dual_two_arm" and "length_m" in meta.fiber:
        return select(MODELS_DIR, "dual_two_arm", float(meta.fiber["length_m"]), variant, ("torchscript",),
                      wanted_for=f"dataset {ds.path}")
    return default_model_path(fiber_name, variant)


def evaluate_windows(data: Path, H: int, pignn: Path | None = None, no_physics: Path | None = None,
                     fractions_dir: Path | None = None, untrained_data: Path | None = None) -> dict:
    """The windows protocol (see the module docstring) on the dataset ``data``: pignn and no_physics (default: the
    shipped models that fit the dataset) beside the trivial baselines, optionally the data-fraction models of
    ``fractions_dir`` and the untrained fiber's dataset; with the study's aims."""
    ds = read_dataset(data)
    fiber_name = str(ds.meta.fiber.get("name", "fiber_0p6"))
    default = lambda variant: default_model(ds, fiber_name, variant)  # noqa: E731
    paths = {"pignn": pignn or default("pignn"), "no_physics": no_physics or default("no_physics")}
    models = {}
    for name, path in paths.items():
        model, md = load_any(Path(path))
        check_fits(Path(path), md, ds)
        models[name] = (model, md)
    result: dict = {"data": str(ds.path), "dataset_sha256": ds.sha256, "source": ds.meta.source, "horizon": H,
                    "models": {k: str(v) for k, v in paths.items()}}
    result["predictors"] = evaluate_all(ds, models, H)
    if fractions_dir is not None:
        found: dict = {}
        for p in sorted(Path(fractions_dir).glob("*_f*.*")):
            mt = re.fullmatch(r"(pignn|no_physics)_f([0-9.]+)\.(pt|ckpt)", p.name)
            if mt and not (p.suffix == ".ckpt" and p.with_suffix(".pt").exists()):
                found.setdefault(mt.group(2), {})[mt.group(1)] = p
        if not found:
            raise DataError(f"{fractions_dir}: no <variant>_f<fraction>.pt/.ckpt models found")
        result["data_fraction"] = {}
        for frac, variants in sorted(found.items(), key=lambda kv: float(kv[0])):
            fm = {}
            for name, p in variants.items():
                model, md = load_any(p)
                check_fits(p, md, ds)
                fm[name] = (model, md)
            result["data_fraction"][frac] = evaluate_all(ds, fm, H, baselines=False)
    if untrained_data is not None:
        uds = read_dataset(untrained_data)
        for name, (_model, md) in models.items():
            check_fits(Path(paths[name]), md, uds, check_length=False)
        unt = evaluate_all(uds, models, H)
        unt["fiber"] = uds.meta.fiber
        unt["ratio_err10_pignn"] = round(unt["pignn"][f"err{H}_cm"] / max(result["predictors"]["pignn"][f"err{H}_cm"], 1e-12), 3)
        result["untrained_fiber"] = unt
    pr = result["predictors"]
    aims = {"pignn_errH_le_half_constant_velocity": pr["pignn"][f"err{H}_cm"] <= 0.5 * pr["constant_velocity"][f"err{H}_cm"]}
    if "data_fraction" in result:
        low = min(result["data_fraction"], key=float)
        dfl = result["data_fraction"][low]
        if "pignn" in dfl and "no_physics" in dfl:
            aims[f"pignn_beats_no_physics_at_{low}"] = dfl["pignn"][f"err{H}_cm"] < dfl["no_physics"][f"err{H}_cm"]
    if "untrained_fiber" in result:
        aims["untrained_le_1p5x_trained"] = result["untrained_fiber"]["ratio_err10_pignn"] <= 1.5
    result["aims"] = aims
    return result

"""Building and setting up the physics-structured model from a dataset: the rod's layout, initial θ, θ identification.

- Rest lengths: the dataset's measured ones (``rest_lengths_m``, recordings) or, for rig data, the median segment
  lengths of the training windows (the data, not the fiber file: irregular spacing stays first-class).
- Driven markers follow the linear velocity of their control group: a ``marker_velocity`` group's d inputs, or the
  first d inputs of a gripper twist (``planar_twist`` (vx, vy, ωz), ``spatial_twist``/``twist`` (v, ω)).
- Gravity from the data (``gravity_m_s2``); a surface with friction in the planar table cell (d = 2, no gravity given).
- Initial θ per unit ρA: EI/ρA from the dataset's fiber when it gives EI and ρA (or E, ρ, diameter), its friction;
  else the config's guesses. Then `identify` (config ``model.structure.fit``).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from coiler.core.errors import DataError
from coiler.core.rod_material import rod_material
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import MARKER_VELOCITY, DatasetMeta, Windows
from coiler.predictor.model import PIGNN
from coiler.predictor.rod_step import BOUNDS, RodStep, identify
from coiler.predictor.structured import StructuredModel, SubsteppedRod, structured_model

TWIST_KINDS = ("planar_twist", "spatial_twist", "twist")


def driven_inputs(meta: DatasetMeta) -> list[tuple[int, list[int]]]:
    """(node, the d inputs that are its linear velocity) per control group (ValueError for an unknown kind)."""
    out = []
    for g in meta.control_layout:
        kind, inputs = g.get("kind"), [int(k) for k in g["inputs"]]
        if kind == MARKER_VELOCITY or kind in TWIST_KINDS:
            if len(inputs) < meta.d:
                raise ValueError(f"control group of node {g['node']} ({kind}) has {len(inputs)} inputs, needs >= d = {meta.d}")
            out.append((int(g["node"]), inputs[:meta.d]))
        else:
            raise ValueError(f"control group kind '{kind}' of node {g['node']}: the rod step knows {MARKER_VELOCITY}, "
                             f"{', '.join(TWIST_KINDS)}")
    return out


def clamped_neighbours(meta: DatasetMeta) -> list[tuple[int, int, list[int], list[int]]]:
    """(neighbour, held node, linear inputs, angular inputs) per gripper-twist group at an end of the fiber: the marker
    next to the held one moves rigidly with the gripper (``model.structure.clamp_rotation``)."""
    out = []
    n_ang = 1 if meta.d == 2 else 3
    for g in meta.control_layout:
        node, inputs = int(g["node"]), [int(k) for k in g["inputs"]]
        if g.get("kind") in TWIST_KINDS and len(inputs) >= meta.d + n_ang and node in (0, meta.N - 1):
            nb = 1 if node == 0 else meta.N - 2
            if nb not in meta.fixed_nodes:
                out.append((nb, node, inputs[:meta.d], inputs[meta.d:meta.d + n_ang]))
    return out


def has_surface(meta: DatasetMeta) -> bool:
    """The planar table cell: the fiber lies on the table (friction in the plane, gravity normal to it)."""
    return meta.d == 2 and not meta.gravity_m_s2


def initial_theta(meta: DatasetMeta, cfg: PredictorConfig) -> dict:
    """Initial θ per unit ρA (see the module docstring) and where each came from."""
    sc = cfg.model.structure
    fib = meta.fiber or {}
    kb, src = sc.bending_m4_s2, "config"
    if kb is None:
        try:  # EI/ρA by the one fiber → rod mapping, if the dataset's fiber gives them
            m = rod_material(fib, where="dataset fiber")
            kb, src = m.bending_stiffness_nm2 / m.mass_per_length_kg_m, "fiber"
        except DataError:
            kb, src = 1e-3, "guess"
    mu = sc.friction
    if mu is None:
        mu = float(fib.get("friction", 0.0)) or 0.3
    return {"bending_m4_s2": float(kb), "stretch_m2_s2": sc.stretch_m2_s2, "damping_1_s": sc.damping_1_s,
            "friction": float(mu), "bending_from": src}


def data_rest_lengths(meta: DatasetMeta, win: Windows | None) -> list[float]:
    """The dataset's rest lengths, else the median segment lengths of the windows' last states (else equal spacing)."""
    if meta.rest_lengths_m:
        return [float(v) for v in meta.rest_lengths_m]
    if win is not None and len(win):
        seg = np.linalg.norm(np.diff(win.history[:, -1], axis=1), axis=-1)
        return np.median(seg, axis=0).tolist()
    length = float((meta.fiber or {}).get("length_m", 1.0))
    return [length / (meta.N - 1)] * (meta.N - 1)


def substeps(meta: DatasetMeta, cfg: PredictorConfig) -> int:
    """Rod steps per model step (``model.structure.rod_rate_hz``; 0: one): round(rate · Δt), at least 1."""
    rate = cfg.model.structure.rod_rate_hz
    return max(1, round(rate * meta.dt_s)) if rate > 0 else 1


def make_rod(meta: DatasetMeta, cfg: PredictorConfig, rest_lengths_m: list[float], theta: dict) -> RodStep | SubsteppedRod:
    """The rod step for the dataset's layout on ``rest_lengths_m`` with θ = ``theta`` (`initial_theta`'s keys); with
    sub-stepping (`substeps` > 1) n fine steps of Δt/n as one (`SubsteppedRod`)."""
    n = substeps(meta, cfg)
    fine = RodStep(N=meta.N, d=meta.d, n_u=meta.n_u, dt_s=meta.dt_s / n, rest_lengths_m=rest_lengths_m,
                   fixed_nodes=list(meta.fixed_nodes), driven=driven_inputs(meta), gravity_m_s2=list(meta.gravity_m_s2),
                   surface=has_surface(meta), bending_m4_s2=theta["bending_m4_s2"], stretch_m2_s2=theta["stretch_m2_s2"],
                   damping_1_s=theta["damping_1_s"], friction=max(theta["friction"], BOUNDS["friction"][0]),
                   v_eps_m_s=cfg.model.structure.v_eps_m_s, implicitness=cfg.model.structure.implicitness,
                   clamped=clamped_neighbours(meta) if cfg.model.structure.clamp_rotation else None)
    return SubsteppedRod(fine, n) if n > 1 else fine


def build_structured(meta: DatasetMeta, cfg: PredictorConfig, gnn: PIGNN, rest_lengths_m: list[float]) -> StructuredModel:
    """A fresh structured model (rod with the initial θ + the given residual network)."""
    rod = make_rod(meta, cfg, rest_lengths_m, initial_theta(meta, cfg))
    with torch.no_grad():  # the residual starts at zero: the untrained model is the rod step
        gnn.decoder.net[-1].weight.zero_()
        gnn.decoder.net[-1].bias.zero_()
    return structured_model(rod, gnn)


def fit_theta(model: StructuredModel, win: Windows, cfg: PredictorConfig, seed: int) -> dict:
    """Identify θ on the training windows (rod alone) per ``model.structure.fit``; returns the record for the log."""
    sc = cfg.model.structure
    before = model.rod.theta_dict()
    record = {"fit": sc.fit, "theta_initial": before}
    if sc.fit == "joint" or sc.fit_iterations == 0:
        return record
    H = min(sc.fit_rollout_steps, win.controls.shape[1])
    hist = torch.as_tensor(win.history, dtype=torch.float64)
    ctrl = torch.as_tensor(win.controls[:, :H], dtype=torch.float64)
    fut = torch.as_tensor(win.future[:, :H], dtype=torch.float64)
    seen = torch.as_tensor(win.future_confidence[:, :H] > 0.0, dtype=torch.float64).unsqueeze(-1)
    w = seen * model.rod.free_dof.view(model.N, model.d)[:, :1].view(1, 1, model.N, 1)
    losses = identify(model.rod, hist, ctrl, fut, w, iterations=sc.fit_iterations, batch=sc.fit_windows, seed=seed)
    record.update(theta_fitted=model.rod.theta_dict(), fit_rmse_cm_first=100.0 * math.sqrt(losses[0]),
                  fit_rmse_cm_last=100.0 * math.sqrt(min(losses)), horizon_steps=H)
    return record


def refit_to_recording(model: StructuredModel, meta: DatasetMeta, win: Windows, cfg: PredictorConfig,
                       seed: int) -> tuple[StructuredModel, dict]:
    """A copy of a trained structured model moved to a new fiber's recording (`coiler adapt`): the rod rebuilt on the
    recording's rest lengths (`data_rest_lengths`: another length or spacing is taken from the data, not the start)
    and θ re-identified on ``win`` by the same L-BFGS fit as training, starting from the start's θ; the residual network
    is copied unchanged. This is the structured variant's cheap adaptation step: four parameters and N − 1 lengths,
    so a few seconds of data determine them, where the networks' weights need many more.
    Returns (model, record with rest lengths and θ before / after and the fit's RMSE)."""
    rest_before = [float(v) for v in model.rod.rest.tolist()]
    rest = data_rest_lengths(meta, win)
    theta = model.rod.theta_dict()
    rod = make_rod(meta, cfg, rest, theta)
    with torch.no_grad():
        rod.log_theta.copy_(model.rod.log_theta)  # exactly the start's θ (theta_dict reports μ = 0 off the table)
    new = structured_model(rod, copy.deepcopy(model.gnn))
    sc = cfg.model.structure
    fit_cfg = cfg if sc.fit != "joint" and sc.fit_iterations > 0 else cfg.model_copy(update={"model": cfg.model.model_copy(
        update={"structure": sc.model_copy(update={"fit": "fit_then_joint", "fit_iterations": max(sc.fit_iterations, 60)})})})
    record = fit_theta(new, win, fit_cfg, seed)
    new.eval()
    record.update(length_m_before=round(sum(rest_before), 5), length_m_after=round(sum(rest), 5),
                  rest_lengths_m=[round(v, 6) for v in rest])
    return new, record


def residual_targets(model: StructuredModel, win: Windows) -> np.ndarray:
    """(S, N, d) what the rod leaves of the recorded one-step velocity (m/s), for the residual's normalisation."""
    with torch.no_grad():
        v_rod = torch.cat([model.rod(torch.as_tensor(win.history[a:a + 1024]), torch.as_tensor(win.controls[a:a + 1024, 0]))[0]
                           for a in range(0, len(win), 1024)]).double().numpy()
    return (win.future[:, 0] - win.history[:, -1]) / model.dt_s - v_rod


def param_groups(model: StructuredModel, cfg: PredictorConfig, lr: float) -> list[dict]:
    """Adam groups: the residual network at ``lr``; log θ at ``theta_lr`` (frozen with fit 'fit_frozen')."""
    sc = cfg.model.structure
    groups = [{"params": list(model.gnn.parameters()), "lr": lr}]
    if sc.fit == "fit_frozen" or sc.theta_lr == 0.0:
        model.rod.log_theta.requires_grad_(False)
    else:
        groups.append({"params": [model.rod.log_theta], "lr": sc.theta_lr})
    return groups

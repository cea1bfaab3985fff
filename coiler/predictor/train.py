"""Training the PIGNN: data loss (eq 11) + physics loss (eq 12) balanced by gradient norms (eqs 13–15).

Per step: Loss_d = mean over free keypoints the sensor saw at t+1 (confidence > 0) of ‖X̂(t+1) − X(t+1)‖² / (Δt·σ_v)²
(dimensionless); Loss_p from `physics_loss` or, for ``residual: rollout`` (the default), `physics_loss_rollout` on the
network's own R-step rollout from X(t) under the recorded controls (the windows then carry R controls, for both
variants, so "w/o physical" trains on the same samples); their gradients g_d, g_p w.r.t. all parameters are computed separately,
α = ‖g_p‖/(‖g_d‖+‖g_p‖+ε), β = ‖g_d‖/(…) (eq 14), and the parameters take the step of the combined
gradient α·g_d + β·g_p (eq 15, with Adam as the optimiser). After ``warmup_epochs`` data-only epochs
(the paper first trains the GNN, then adds the physics). The no-physics variant ("w/o physical") is the
same network, data, seed and schedule with the physics term off.

Input noise (Learning to Simulate): a random walk over the history with std ``noise_std_m`` at the last
state; the target is the observed X(t+1), so the network learns to correct its own drift.
Epoch counts (epochs, warm-up, patience) are passes over the full training split when ``scale_epochs``
(`coiler.predictor.config.epoch_schedule`): a run on 10 % of the data takes 10× the epochs, about as many steps.
Early stopping on the validation split's mean 1..H-step rollout error; the best weights are kept — for the
physics-informed variant only among epochs trained with the physics term (else the warm-up weights, i.e. a
network that never saw Loss_p, could be shipped as the PIGNN).
"""

from __future__ import annotations

import copy
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from coiler.core.config import validate
from coiler.core.errors import DataError
from coiler.predictor.baselines import Ridge
from coiler.predictor.clamps import clamp_tangents, tool_frame_tangents
from coiler.predictor.config import PredictorConfig, epoch_schedule
from coiler.predictor.dataset import MARKER_VELOCITY, DatasetMeta, FiberDataset, Windows, windows
from coiler.predictor.evaluate import deform_errors, mean_rollout_cm, predict_rollout, rollout_errors
from coiler.predictor.model import PIGNN, count_parameters
from coiler.predictor.physics_loss import ClampTangents, RodParams, physics_loss, physics_loss_rollout, residual_rows, set_balanced_gradients
from coiler.predictor.structured import StructuredModel
from coiler.predictor.structured_fit import build_structured, data_rest_lengths, fit_theta, param_groups, residual_targets
from coiler.report import to_json

CHECKPOINT_FORMAT = "coiler-pignn-checkpoint"
CHECKPOINT_VERSION = 2  # 2: plain data only (metadata as JSON strings), read with weights_only=True


@dataclass
class TrainResult:
    """What a training run produced."""

    checkpoint: Path
    best_val_cm: float
    best_epoch: int
    epochs_run: int
    seconds: float
    n_parameters: int
    n_train_samples: int
    alpha_last: float | None
    beta_last: float | None
    log: list[dict] = field(default_factory=list)


def build_model(meta: DatasetMeta, cfg: PredictorConfig, rest_lengths_m: list[float] | None = None) -> PIGNN | StructuredModel:
    """A fresh PIGNN for the dataset's layout; with ``model.structure.enabled`` the structured model around it (its rod
    on ``rest_lengths_m``, default `coiler.predictor.structured_fit.data_rest_lengths` without windows)."""
    mc = cfg.model
    if mc.structure.enabled:
        gnn = build_model(meta, cfg.model_copy(update={"model": mc.model_copy(update={"structure": type(mc.structure)()})}))
        return build_structured(meta, cfg, gnn, rest_lengths_m or data_rest_lengths(meta, None))
    kinematic = [list(g["inputs"]) if g.get("kind") == MARKER_VELOCITY else [] for g in meta.control_layout]
    arc = None
    if meta.rest_lengths_m:  # irregular spacing: the arc-length feature from the measured rest lengths
        cum = np.concatenate([[0.0], np.cumsum(meta.rest_lengths_m)])
        arc = (cum / cum[-1]).tolist()
    return PIGNN(N=meta.N, d=meta.d, n_u=meta.n_u, m=mc.history, dt_s=meta.dt_s, fixed_nodes=list(meta.fixed_nodes),
                 driven_nodes=list(meta.driven_nodes), hidden=mc.hidden, message_steps=mc.message_steps,
                 attention=mc.attention, radius_spacings=mc.radius_spacings,
                 kinematic_inputs=kinematic if any(kinematic) else None, arc_fraction=arc,
                 control_edges_all=mc.control_edges_all, linear_prior=mc.linear_prior)


def build_model_for_state(meta: DatasetMeta, cfg: PredictorConfig, state: dict) -> PIGNN | StructuredModel:
    """A fresh model that ``state`` (a saved state dict) fits: a structured rod is built on the state's own rest
    lengths, since its derived matrices (mass, bending) are not stored."""
    rest = state["rod.rest"].tolist() if cfg.model.structure.enabled and "rod.rest" in state else None
    return build_model(meta, cfg, rest)


def rod_params(meta: DatasetMeta, cfg: PredictorConfig) -> RodParams:
    """Residual parameters from the dataset's nominal fiber and the physics config."""
    pc = cfg.training.physics
    return RodParams.from_fiber(meta.fiber, where=f"dataset fiber '{meta.fiber.get('name', '?')}'",
                                damping_n_s_m2=pc.damping_n_s_m2, v_eps_m_s=pc.v_eps_m_s,
                                strain_ref=pc.strain_ref, axial_weight=pc.axial_weight, transverse_weight=pc.transverse_weight,
                                tolerance_rho_a_g=pc.tolerance_rho_a_g,
                                clamp_tolerance_rho_a_g=pc.clamp_tolerance_rho_a_g, rest_lengths_m=tuple(meta.rest_lengths_m),
                                gravity_m_s2=tuple(meta.gravity_m_s2))


def transverse_node_weight(meta: DatasetMeta, margin: int, rows: tuple[int, int] | None = None) -> torch.Tensor:
    """Weights of the transverse residual rows (nodes lo..hi of ``rows``, default 2..N−3): 0 within ``margin`` spacings
    of a driven node."""
    lo, hi = rows if rows is not None else (2, meta.N - 3)
    nodes = torch.arange(lo, hi + 1, dtype=torch.float64)
    w = torch.ones(hi - lo + 1, dtype=torch.float64)
    for j in meta.driven_nodes:
        w[(nodes - j).abs() <= margin] = 0.0
    return w


def select_train_names(ds: FiberDataset, fraction: float, seed: int) -> list[str]:
    """A seeded subset (by trajectory) of the training split; at least one trajectory."""
    names = ds.names("train")
    if not names:
        raise DataError(f"{ds.path}: the training split is empty")
    k = max(1, int(math.ceil(fraction * len(names) - 1e-9)))
    order = np.random.default_rng(seed + 7919).permutation(len(names))
    return sorted(names[i] for i in order[:k])


def set_normalisation(model: PIGNN | StructuredModel, win: Windows, meta: DatasetMeta) -> None:
    """σ_v, mean spacing, σ_u, σ_out from training windows (free keypoints only); with a linear prior, fit it first
    (ridge regression on the same windows) and take σ_out of what it leaves; a structured model's residual network
    takes σ_out of what its rod step leaves."""
    free = [i for i in range(meta.N) if i not in meta.fixed_nodes]
    h = win.history
    vel = np.diff(h, axis=1)[:, :, free] / meta.dt_s
    step = win.future[:, 0] - h[:, -1]
    if isinstance(model, StructuredModel):
        step = meta.dt_s * residual_targets(model, win)
        model = model.gnn
    if model.use_linear_prior:
        if h.shape[1] < 3:
            raise DataError("model.linear_prior needs model.history >= 2")
        ridge = Ridge.fit(h[:, -3:], win.controls[:, 0], win.future[:, 0], model.prior_anchor, meta.dt_s)
        model.set_linear_prior(ridge.W.float())
        with torch.no_grad():
            prior, _ = ridge.batched(torch.as_tensor(h[:, -3:]), torch.as_tensor(win.controls[:, 0]))
        step = step - meta.dt_s * prior.numpy()
    target = step[:, free] / meta.dt_s
    if win.future_confidence is not None:
        target = target[win.future_confidence[:, 0][:, free] > 0.0]  # a hidden marker's fill-in is not a label
    spacing = np.linalg.norm(np.diff(h[:, -1], axis=1), axis=-1).mean()
    u_std = win.controls[:, 0].std(axis=0)
    model.set_normalisation(float(vel.std()), float(spacing), torch.as_tensor(u_std, dtype=torch.float32), float(target.std()))


def _noisy(hist: torch.Tensor, std: float, gen: torch.Generator) -> torch.Tensor:
    if std <= 0:
        return hist
    steps = hist.shape[1]
    inc = torch.randn(hist.shape, generator=gen) * (std / math.sqrt(steps))
    return hist + torch.cumsum(inc, dim=1)


def save_checkpoint(path: Path, model: PIGNN, meta: DatasetMeta, cfg: PredictorConfig, info: dict) -> None:
    """Write a checkpoint of plain data only (loadable with ``torch.load(weights_only=True)``, so no code runs).

    Layout (format_version 2): ``format``, ``format_version``, ``state_dict`` (name → tensor), and ``meta_json``,
    ``config_json``, ``info_json`` (the dataset meta, the predictor config and the training record as JSON strings).
    """
    torch.save({"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
                "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
                "meta_json": to_json(asdict(meta)), "config_json": to_json(cfg.model_dump()), "info_json": to_json(info)}, path)


def load_checkpoint(path: Path | str) -> tuple[PIGNN, DatasetMeta, PredictorConfig, dict]:
    """Rebuild the model of a training checkpoint; a foreign, corrupt or crafted file is a one-line `DataError`.

    Read with ``weights_only=True``: a pickle that would construct anything but tensors and plain containers is
    refused before any of it runs. Version-1 checkpoints (the same fields as dicts) still load if they hold only
    plain data.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: checkpoint not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 — any unpickling failure means "not a checkpoint"
        raise DataError(f"{path}: not a readable {CHECKPOINT_FORMAT} file: it is corrupt or holds objects other than "
                        f"tensors and plain data (refused without running them; {type(err).__name__}; a version-1 checkpoint "
                        f"you wrote yourself converts with `python -m coiler.predictor.upgrade_checkpoint`)") from None
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
        raise DataError(f"{path}: not a {CHECKPOINT_FORMAT} file")
    try:
        if "meta_json" in blob:
            m, raw_cfg, info = (json.loads(blob[k]) for k in ("meta_json", "config_json", "info_json"))
        else:
            m, raw_cfg, info = dict(blob["meta"]), blob["config"], dict(blob["info"])
        state = blob["state_dict"]
        if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
            raise DataError(f"{path}: field 'state_dict' must map parameter names to tensors")
        m = dict(m)
        for key in ("fixed_nodes", "control_layout", "control_names"):
            m[key] = tuple(m[key])
        for key in ("rest_lengths_m", "gravity_m_s2"):  # optional (checkpoints of older code lack them)
            m[key] = tuple(m.get(key, ()))
        meta = DatasetMeta(**m)
    except DataError:
        raise
    except (KeyError, TypeError, ValueError) as err:
        raise DataError(f"{path}: malformed checkpoint ({type(err).__name__}: {err})") from None
    cfg = validate(PredictorConfig, raw_cfg, f"{path} (config)")
    if not all(bool(torch.isfinite(v).all()) for v in state.values() if v.is_floating_point()):
        raise DataError(f"{path}: checkpoint weights hold NaN/inf")
    try:
        model = build_model_for_state(meta, cfg, state)
        model.load_state_dict(state)
    except (RuntimeError, ValueError, TypeError, KeyError, IndexError) as err:
        raise DataError(f"{path}: checkpoint weights do not fit its model config ({type(err).__name__})") from None
    model.eval()
    return model, meta, cfg, dict(info)


def train(ds: FiberDataset, cfg: PredictorConfig, out_dir: Path | str, command: str = "", progress: bool = True,
          name: str = "model") -> TrainResult:
    """Train on ``ds`` (train split, ``data_fraction`` of it), validate on its val split, save ``<out_dir>/<name>.ckpt``."""
    tc = cfg.training
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = ds.meta
    m = cfg.model.history
    old_threads = torch.get_num_threads()
    torch.set_num_threads(tc.threads)
    try:
        torch.manual_seed(tc.seed)
        gen = torch.Generator().manual_seed(tc.seed)
        rng = np.random.default_rng(tc.seed)
        names = select_train_names(ds, tc.data_fraction, tc.seed)
        # The 'rollout' residual needs the recorded controls of R steps; both variants then train on the same windows.
        ph = tc.physics
        horizon = max(ph.rollout_steps if ph.residual == "rollout" else 1, tc.data_rollout_steps)
        sc = cfg.model.structure
        if sc.enabled:
            horizon = max(horizon, sc.fit_rollout_steps)
        win = windows(ds, names, m, horizon=horizon)
        val_names = ds.names("val") or names
        val = windows(ds, val_names, m, horizon=tc.val_horizon, stride=2)
        if len(win) == 0:
            raise DataError(f"{ds.path}: no training windows (trajectories shorter than m+2 = {m + 2} samples)")
        structure = None
        if sc.enabled:  # the rod on the data's rest lengths, θ identified first (per model.structure.fit)
            model = build_model(meta, cfg, data_rest_lengths(meta, win))
            structure = fit_theta(model, win, cfg, tc.seed)
        else:
            model = build_model(meta, cfg)
        set_normalisation(model, win, meta)
        rod = rod_params(meta, cfg) if tc.physics.enabled else None  # no_physics needs no (possibly unknown) parameters
        clamp_seq, c_tool = None, None
        if tc.physics.enabled and ph.clamp_tangents:  # the clamps' tangents at t+1..t+R of every window
            if ph.residual != "rollout":
                raise DataError("training.physics.clamp_tangents needs residual: rollout")
            c_tool = tool_frame_tangents(ds, names)
            clamp_seq = clamp_tangents(meta, c_tool, win.gripper_pose[:, m + 1:m + 1 + ph.rollout_steps])
        node_weight = transverse_node_weight(meta, ph.end_margin_nodes, residual_rows(meta.N, clamp_seq))
        hist_all = torch.as_tensor(win.history, dtype=torch.float32)
        ctrl_seq = torch.as_tensor(win.controls, dtype=torch.float32)
        ctrl_all = ctrl_seq[:, 0]
        K = tc.data_rollout_steps
        target_all = torch.as_tensor(win.future[:, 0], dtype=torch.float32)
        target_seq = torch.as_tensor(win.future[:, :K], dtype=torch.float32)
        # Loss_d counts free keypoints the sensor saw: a hidden marker's fill-in (confidence 0) is not a label.
        seen_all = torch.as_tensor(win.future_confidence[:, 0] > 0.0, dtype=torch.float32).unsqueeze(-1)
        seen_seq = torch.as_tensor(win.future_confidence[:, :K] > 0.0, dtype=torch.float32).unsqueeze(-1)
        free = model.free_mask.view(1, meta.N, 1)
        scale = meta.dt_s * float(model.out_std)
        params = [p for p in model.parameters() if p.requires_grad]
        if sc.enabled:
            opt = torch.optim.Adam(param_groups(model, cfg, tc.lr), lr=tc.lr)
            params = [p for p in model.parameters() if p.requires_grad]
        else:
            opt = torch.optim.Adam(params, lr=tc.lr)
        n_epochs, warmup, patience = epoch_schedule(tc)
        gamma = (tc.lr_final / tc.lr) ** (1.0 / max(n_epochs - 1, 1))
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma)
        best = (float("inf"), -1, None)
        if sc.enabled:  # the untrained structured model IS the identified rod (zero residual): a candidate like any epoch
            model.eval()
            val0 = mean_rollout_cm(model, val, meta.dt_s)
            if tc.val_metric == "deform":
                val0 = deform_errors(model, ds, val_names, m)["deform_l1_cm"]
            best = (val0, 0, copy.deepcopy(model.state_dict()))
            structure["rod_only_val_cm"] = val0
        log: list[dict] = []
        alpha = beta = None
        t0 = time.perf_counter()
        S = len(win)
        epochs_run = 0
        for epoch in range(n_epochs):
            epochs_run = epoch + 1
            model.train()
            use_phys = tc.physics.enabled and epoch >= warmup
            order = torch.as_tensor(rng.permutation(S))
            sums = {"loss_d": 0.0, "loss_p": 0.0, "alpha": 0.0, "beta": 0.0}
            n_batches = 0
            bar = tqdm(range(0, S, tc.batch_size), desc=f"{name} epoch {epoch + 1}/{n_epochs}", file=sys.stderr,
                       disable=not progress, leave=False)
            for a in bar:
                idx = order[a:a + tc.batch_size]
                hist = _noisy(hist_all[idx], tc.noise_std_m, gen)
                vel, _ = model.batched(hist, ctrl_all[idx])
                pred = hist[:, -1] + meta.dt_s * vel
                if K == 1:
                    err = (pred - target_all[idx]) / scale
                    w = free * seen_all[idx]
                else:  # the network's own K-step rollout, every step against the recording
                    h1 = torch.cat([hist[:, 1:], pred.unsqueeze(1)], dim=1)
                    rest = predict_rollout(model, h1, ctrl_seq[idx, 1:K], meta.dt_s)
                    err = (torch.cat([pred.unsqueeze(1), rest], dim=1) - target_seq[idx]) / scale
                    w = free.unsqueeze(1) * seen_seq[idx]
                loss_d = ((err * err).sum(-1, keepdim=True) * w).sum() / w.sum().clamp(min=1.0)
                if use_phys:
                    if ph.residual == "rollout":  # x̂(t+1) = pred, then the network's own steps to t+R
                        h1 = torch.cat([hist[:, 1:], pred.unsqueeze(1)], dim=1)
                        states = torch.cat([pred.unsqueeze(1), predict_rollout(model, h1, ctrl_seq[idx, 1:ph.rollout_steps], meta.dt_s)], dim=1)
                        clamps = None if clamp_seq is None else ClampTangents(
                            None if clamp_seq.start is None else clamp_seq.start[idx],
                            None if clamp_seq.end is None else clamp_seq.end[idx])
                        loss_p = physics_loss_rollout(hist.double(), states.double(), meta.dt_s, rod, node_weight=node_weight,
                                                      clamps=clamps).float()
                    else:
                        loss_p = physics_loss(hist.double(), pred.double(), meta.dt_s, rod, form=ph.residual).float()
                    alpha, beta = set_balanced_gradients(loss_d, loss_p, params, tc.physics.eps, tc.physics.physics_share)
                    sums["loss_p"] += float(loss_p.detach())
                    sums["alpha"] += alpha
                    sums["beta"] += beta
                else:
                    opt.zero_grad(set_to_none=True)
                    loss_d.backward()
                torch.nn.utils.clip_grad_norm_(params, 10.0)
                opt.step()
                opt.zero_grad(set_to_none=True)
                sums["loss_d"] += float(loss_d.detach())
                n_batches += 1
            sched.step()
            model.eval()
            figures = rollout_errors(model, val, meta.dt_s)
            val_cm = float(np.mean(figures["per_step_cm"]))
            if tc.val_metric == "deform":
                val_cm = deform_errors(model, ds, val_names, m)["deform_l1_cm"]
            entry = {"epoch": epoch + 1, "val_mean_cm": round(val_cm, 4), "val_err1_cm": round(figures["err1_cm"], 4),
                     "loss_d": sums["loss_d"] / n_batches, "physics": use_phys}
            if use_phys:
                entry.update(loss_p=sums["loss_p"] / n_batches, alpha=sums["alpha"] / n_batches, beta=sums["beta"] / n_batches)
            log.append(entry)
            if progress:
                extra = f" α {entry['alpha']:.3f} β {entry['beta']:.3f} Lp {entry['loss_p']:.3g}" if use_phys else ""
                print(f"{name} epoch {epoch + 1}: Ld {entry['loss_d']:.4g}{extra} val {val_cm:.3f} cm", file=sys.stderr)
            # With physics on, only physics-trained epochs compete (the warm-up is pre-training, not a candidate),
            # and patience counts from the first of them.
            if tc.physics.enabled and not use_phys:
                continue
            if val_cm < best[0] - 1e-6:
                best = (val_cm, epoch + 1, copy.deepcopy(model.state_dict()))
            elif epoch + 1 - max(best[1], warmup if tc.physics.enabled else 0) >= patience:
                break
        if best[2] is None:  # every epoch was warm-up: keep the last weights
            best = (val_cm, epochs_run, copy.deepcopy(model.state_dict()))
        model.load_state_dict(best[2])
        model.eval()
        seconds = time.perf_counter() - t0
        info = {"command": command, "dataset_sha256": ds.sha256, "dataset_path": str(ds.path), "train_trajectories": names,
                "n_train_samples": S, "best_epoch": best[1], "best_val_cm": best[0], "epochs_run": epochs_run,
                "schedule": {"epochs": n_epochs, "warmup_epochs": warmup, "patience": patience},
                "seconds": seconds, "log": log, "rod": asdict(rod) if rod is not None else None,
                "clamp_tangents_tool_frame": None if c_tool is None else {str(k): v.round(5).tolist() for k, v in c_tool.items()},
                "n_parameters": count_parameters(model)}
        if structure is not None:
            info["structure"] = dict(structure, theta_final=model.rod.theta_dict())
        ckpt = out_dir / f"{name}.ckpt"
        save_checkpoint(ckpt, model, meta, cfg, info)
        (out_dir / f"{name}.log.json").write_text(json.dumps(info, indent=1))
        return TrainResult(checkpoint=ckpt, best_val_cm=best[0], best_epoch=best[1], epochs_run=epochs_run, seconds=seconds,
                           n_parameters=count_parameters(model), n_train_samples=S, alpha_last=alpha, beta_last=beta, log=log)
    finally:
        torch.set_num_threads(old_threads)

"""Fine-tuning a shipped predictor to a new fiber from a short recording (issue 15, `coiler adapt`).

The step is the training step of `coiler.predictor.train` on a small batch: the data loss (eq 11) on the recorded next
states plus the physics loss (eq 12) evaluated with the NEW fiber's datasheet values (E, d, ρ, L →
`RodParams.from_fiber`), balanced by gradient norms (α, β of eqs 13–15). What differs from training:
- the start is a trained network (`load_trainable`: the weights and normalisation of a TorchScript file), or a fresh
  one of the same network config (``from_scratch``), whose normalisation is then set from the recording;
- only the decoder moves (``trainable``; from scratch: every weight), and the data loss is over the network's own
  10-step rollout under the recorded controls (``data_steps``): with 100–200 windows, moving all weights on one-step
  labels fitted them while the 10-step error rose (measured, docs/adaptation.md);
- a budget of gradient steps (not epochs: a 10 s recording holds ~20 windows), a linear learning-rate warm-up then a
  constant rate, and early stopping on the recording's validation part, scored every ``eval_every`` steps by the mean
  1..10-step rollout error; the best weights are kept (the start itself competes: adaptation never returns a model
  worse on the validation part than the one it started from);
- ``physics_only``: label-free adaptation, the physics loss alone on the recording's states and the network's own
  rollouts under the recorded controls (no next-state labels used);
- ``data_only``: a physics-informed start fine-tuned with the data loss alone (a diagnosis: is it the start's weights
  or the physics term during adaptation that decides the figure; `coiler bench adapt --starts pignn_data_only`).

`adapt_step` is shared with online adaptation (`coiler run --adapt online`); its names are a contract (see the
``adapt``/``online-adapt`` contract of issue 15): ``load_trainable(path)`` and ``adapt_step(model, optimizer, batch,
rod_params, cfg)``.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from coiler.core.config import validate
from coiler.core.errors import ConfigError, DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import DatasetMeta, FiberDataset, Trajectory, Windows, split_names, windows
from coiler.predictor.evaluate import mean_rollout_cm, predict_rollout, rollout_errors
from coiler.predictor.export import _load, export_torchscript, load_predictor, make_metadata, quiet_jit
from coiler.predictor.manifest import LENGTH_REL_TOL, cell_name, file_sha256, write_manifest_entry
from coiler.predictor.model import PIGNN
from coiler.predictor.physics_loss import RodParams, physics_loss, physics_loss_rollout, set_balanced_gradients
from coiler.predictor.structured import StructuredModel
from coiler.predictor.structured_fit import data_rest_lengths, fit_theta, refit_to_recording
from coiler.predictor.train import build_model, build_model_for_state, set_normalisation

VAL_HORIZON = 10  # validation / held-out figures: the 10-step rollout error (the err10_cm)


# ------------------------------------------------------------------------------------------ loading
def meta_from_metadata(metadata: dict) -> DatasetMeta:
    """The dataset layout a model file was trained on, rebuilt from its metadata (N, d, n_u, dt, layout, fiber; the
    gravity and rest lengths where the file records them: files exported before they were recorded rebuild without)."""
    try:
        return DatasetMeta(N=int(metadata["N"]), d=int(metadata["d"]), n_u=int(metadata["n_u"]), dt_s=float(metadata["dt_s"]),
                           fixed_nodes=tuple(int(i) for i in metadata["fixed_nodes"]),
                           control_layout=tuple(dict(g) for g in metadata["control_layout"]),
                           control_names=tuple(str(n) for n in metadata["control_names"]),
                           fiber=dict(metadata.get("fiber") or {}), source=str(metadata.get("dataset_source", "")),
                           perception=str(metadata.get("dataset_perception", "")),
                           gravity_m_s2=tuple(float(g) for g in metadata.get("gravity_m_s2") or ()),
                           rest_lengths_m=tuple(float(h) for h in metadata.get("rest_lengths_m") or ()))
    except (KeyError, TypeError, ValueError) as err:
        raise DataError(f"model metadata lacks the layout to rebuild the network ({type(err).__name__}: {err})") from None


def config_from_metadata(metadata: dict, where: str = "model metadata") -> PredictorConfig:
    """The predictor config a model file was trained with (defaults fill fields older files lack)."""
    return validate(PredictorConfig, dict(metadata.get("config") or {}), f"{where} (config)")


def load_trainable(path: str | Path) -> tuple[PIGNN | StructuredModel, dict]:
    """An eager `PIGNN` (or `StructuredModel`, for a structured file) carrying the weights and normalisation of a
    TorchScript predictor file, plus its metadata.

    The file is loaded through the export path (manifest sha256 check, format check); the network is rebuilt from
    the metadata's layout and config and takes the file's state dict exactly (strict), so its predictions equal the
    TorchScript file's. One-line `DataError` for a file whose weights do not fit its own metadata.
    """
    path = Path(path)
    module, metadata = _load(path)
    meta = meta_from_metadata(metadata)
    cfg = config_from_metadata(metadata, str(path))
    with quiet_jit():
        state = {k: v.detach().clone() for k, v in module.state_dict().items()}
    try:
        model = build_model_for_state(meta, cfg, state)
        # files exported before kin_keep / kin_select became non-persistent carry them; they derive from the layout
        derived = {k for k, _ in model.named_buffers()} - set(model.state_dict())
        for key in derived & set(state):
            if not torch.equal(state.pop(key), dict(model.named_buffers())[key]):
                raise ValueError(f"buffer {key} differs from the one its control layout gives")
        model.load_state_dict(state)
    except (RuntimeError, ValueError, TypeError, KeyError, IndexError) as err:
        raise DataError(f"{path}: weights do not fit the network its metadata describes ({type(err).__name__})") from None
    model.eval()
    return model, dict(metadata)


def rod_params_for(fiber: dict, cfg: PredictorConfig, meta: DatasetMeta, where: str = "fiber") -> RodParams:
    """Residual parameters of ``fiber`` (a fiber file's fields: E, ρ, diameter, friction) with the physics config's
    allowances — the new fiber's datasheet values, never the start model's training fiber."""
    pc = cfg.training.physics
    return RodParams.from_fiber(fiber, where=where, damping_n_s_m2=pc.damping_n_s_m2, v_eps_m_s=pc.v_eps_m_s,
                                strain_ref=pc.strain_ref, axial_weight=pc.axial_weight, transverse_weight=pc.transverse_weight,
                                tolerance_rho_a_g=pc.tolerance_rho_a_g, rest_lengths_m=tuple(meta.rest_lengths_m),
                                gravity_m_s2=tuple(meta.gravity_m_s2))


# ------------------------------------------------------------------------------------------ one step
def _split_batch(batch) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
    if not isinstance(batch, (tuple, list)) or len(batch) not in (3, 4):
        raise ValueError("batch must be (history, controls, next_states[, seen])")
    history, controls, nxt = (torch.as_tensor(b, dtype=torch.float32) for b in batch[:3])
    seen = None if len(batch) == 3 or batch[3] is None else torch.as_tensor(batch[3], dtype=torch.float32)
    if controls.dim() == 2:
        controls = controls.unsqueeze(1)
    if nxt.dim() == 3:
        nxt = nxt.unsqueeze(1)
    if seen is not None and seen.dim() == 2:
        seen = seen.unsqueeze(1)
    return history, controls, nxt, seen


def adapt_step(model: PIGNN, optimizer: torch.optim.Optimizer, batch, rod_params: RodParams | None, cfg: PredictorConfig,
               mode: str = "both", generator: torch.Generator | None = None, data_steps: int = 1,
               anchor: dict[str, Tensor] | None = None, anchor_weight: float = 0.0) -> dict:
    """One gradient step of data + physics loss; returns the loss figures.

    batch = (history, controls, next_states[, seen]):
    - history (B, m+1, N, d) m: observed keypoints X(t−m..t), oldest first;
    - controls (B, n_u) u(t), or (B, R, n_u) u(t..t+R−1) (the recorded controls of the next R steps);
    - next_states (B, N, d) m: the OBSERVED next keypoints X(t+1) (states, not velocities), or (B, R', N, d) with the
      first one X(t+1) (only it is used by the data loss);
    - seen (optional, (B, N) or (B, R', N)): the sensor's confidence in X(t+1) > 0; a hidden marker is not a label.
    rod_params: the residual parameters (`rod_params_for` with the NEW fiber); None = data loss only.
    cfg: a `PredictorConfig` (the start model's, `config_from_metadata`): its ``training.noise_std_m`` (random-walk input
    noise, 0 = none), ``training.physics`` (residual form, rollout steps, ε of eq 14).
    mode: "both" (α·L_d + β·L_p, gradient-norm balanced, eqs 13–15), "data" (L_d only) or "physics" (L_p only,
    label-free: next_states are not used).
    Physics residual: ``residual: rollout`` with R ≥ 2 controls → the rollout residual on the network's own R-step
    rollout (as in training); with a single control (online use) the one-step incremental form (m ≥ 2) or the absolute
    form (m = 1).
    data_steps: K > 1 takes L_d over the network's own K-step rollout under the recorded controls (needs K controls and
    K next states; capped by what the batch holds) — the 10-step figure is a rollout error, one-step labels alone let a
    few fine-tuning steps trade it away.
    anchor / anchor_weight: L2-SP regularisation toward the start's parameters, anchor_weight · Σ‖θ − θ₀‖² / n_params,
    added to the (balanced) gradient; keeps a fine-tuned network near what 10 000 samples taught it.
    Returns {"loss_d", "loss_p" (None without physics), "alpha", "beta" (None unless mode "both"), "grad_norm"}.
    """
    if mode not in ("both", "data", "physics"):
        raise ValueError(f"mode must be 'both', 'data' or 'physics', got {mode!r}")
    if mode != "data" and rod_params is None:
        raise ValueError(f"mode {mode!r} needs rod_params (the physics loss)")
    history, controls, nxt, seen = _split_batch(batch)
    tc, ph = cfg.training, cfg.training.physics
    dt = model.dt_s
    model.train()
    hist = history
    if tc.noise_std_m > 0:
        steps = hist.shape[1]
        inc = torch.randn(hist.shape, generator=generator) * (tc.noise_std_m / math.sqrt(steps))
        hist = hist + torch.cumsum(inc, dim=1)
    vel, _ = model.batched(hist, controls[:, 0])
    pred = hist[:, -1] + dt * vel
    params = [p for p in model.parameters() if p.requires_grad]
    loss_d = loss_p = None
    if mode != "physics":
        scale = dt * float(model.out_std)
        w = model.free_mask.view(1, model.N, 1).expand(pred.shape[0], model.N, 1)
        if seen is not None:
            w = w * (seen[:, 0] > 0).to(pred.dtype).unsqueeze(-1)
        K = max(1, min(int(data_steps), controls.shape[1], nxt.shape[1]))
        if K == 1:
            err = ((pred - nxt[:, 0]) / scale).unsqueeze(1)
            w = w.unsqueeze(1)
        else:
            h1 = torch.cat([hist[:, 1:], pred.unsqueeze(1)], dim=1)
            seq = torch.cat([pred.unsqueeze(1), predict_rollout(model, h1, controls[:, 1:K], dt)], dim=1)
            err = (seq - nxt[:, :K]) / scale
            w = model.free_mask.view(1, 1, model.N, 1).expand(pred.shape[0], K, model.N, 1)
            if seen is not None:
                w = w * (seen[:, :K] > 0).to(pred.dtype).unsqueeze(-1)
        loss_d = ((err * err).sum(-1, keepdim=True) * w).sum() / w.sum().clamp(min=1.0)
    if mode != "data":
        R = min(ph.rollout_steps, controls.shape[1])
        if ph.residual == "rollout" and R >= 2:
            h1 = torch.cat([hist[:, 1:], pred.unsqueeze(1)], dim=1)
            states = torch.cat([pred.unsqueeze(1), predict_rollout(model, h1, controls[:, 1:R], dt)], dim=1)
            loss_p = physics_loss_rollout(hist.double(), states.double(), dt, rod_params).float()
        else:
            form = "incremental" if hist.shape[1] >= 3 else "absolute"
            loss_p = physics_loss(hist.double(), pred.double(), dt, rod_params, form=form).float()
    alpha = beta = None
    optimizer.zero_grad(set_to_none=True)
    if mode == "both":
        alpha, beta = set_balanced_gradients(loss_d, loss_p, params, ph.eps, ph.physics_share)
    else:
        (loss_d if mode == "data" else loss_p).backward()
    if anchor is not None and anchor_weight > 0:
        n_par = sum(p.numel() for p in params)
        for name, p in model.named_parameters():
            if p.requires_grad and name in anchor:
                g = 2.0 * anchor_weight / n_par * (p.detach() - anchor[name])
                p.grad = g if p.grad is None else p.grad + g
    grad_norm = float(torch.nn.utils.clip_grad_norm_(params, 10.0))
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    model.eval()
    return {"loss_d": None if loss_d is None else float(loss_d.detach()),
            "loss_p": None if loss_p is None else float(loss_p.detach()),
            "alpha": alpha, "beta": beta, "grad_norm": grad_norm}


# ------------------------------------------------------------------------------------------ the run
@dataclass
class AdaptSettings:
    """How one adaptation runs (defaults: the `coiler adapt` command's)."""

    steps: int = 300  # maximum gradient steps
    batch_size: int = 32
    lr: float = 1e-3  # constant (Adam); training's start rate (only the decoder moves by default)
    lr_scratch: float = 1e-3  # from scratch: training's start rate
    warmup_steps: int = 20  # learning rate ramps linearly from 0 over these steps: Adam's first steps move every weight by
    # ~lr whatever its gradient (bias correction), which undid a trained network's rollouts before the fit could help
    eval_every: int = 20  # validation (mean 1..10-step rollout error) every this many steps
    patience_steps: int = 100  # stop after this many steps without a validation improvement (the validation error
    # typically rises for the first ~15 steps, then falls below the start's)
    seed: int = 0
    mode: str = "both"  # "both", "data" (no_physics starts), "physics" (label-free)
    data_steps: int = 10  # K of the data loss's rollout (adapt_step): the 10-step figure is what adaptation is for
    trainable: str = "decoder"  # fine-tune only the decoder ("all": every weight); from scratch always trains all
    anchor_weight: float = 0.0  # L2-SP toward the start's weights (0 = off; never for from-scratch)
    threads: int = 1


@dataclass
class AdaptResult:
    model: PIGNN | StructuredModel
    steps_run: int
    best_step: int
    best_val_cm: float
    start_val_cm: float
    wall_s: float
    log: list[dict] = field(default_factory=list)


def min_recording_message(ds: FiberDataset, m: int) -> str | None:
    """Why ``ds`` is too short to adapt from, or None. The minimum: a training part with at least one window
    (m+1 history states and the next state) and a validation part with at least one 10-step window (m+11 states),
    i.e. >= 3 trajectories of >= m+11 states each — at 10 Hz about 4 s (`coiler collect --seconds 4`)."""
    train = windows(ds, ds.names("train"), m, horizon=1)
    val = windows(ds, ds.names("val"), m, horizon=VAL_HORIZON)
    if len(train) and len(val):
        return None
    lengths = [tr.keypoints_m.shape[0] for tr in ds.trajectories.values()]
    return (f"{ds.path}: recording too short to adapt from ({sum(lengths) - len(lengths)} samples in {len(lengths)} "
            f"trajectories, {len(train)} training / {len(val)} validation windows): adapting needs >= 3 trajectories of "
            f">= {m + 1 + VAL_HORIZON} states (a training window and a {VAL_HORIZON}-step validation window), about 4 s at "
            f"10 Hz: coiler collect --seconds 4 or more")


def fresh_like(model: PIGNN | StructuredModel, metadata: dict, win: Windows, meta: DatasetMeta, seed: int = 0) -> PIGNN | StructuredModel:
    """A freshly initialised network of the same config as ``model``'s file, normalised on ``win`` (from scratch); a
    structured one gets its rod on the recording's rest lengths with θ identified on ``win`` first, as in training."""
    cfg = config_from_metadata(metadata)
    if isinstance(model, StructuredModel):
        net = build_model(meta, cfg, data_rest_lengths(meta, win))
        fit_theta(net, win, cfg, seed)
    else:
        net = build_model(meta, cfg)
    set_normalisation(net, win, meta)
    return net


def trainable_names(net: PIGNN | StructuredModel, settings: AdaptSettings, from_scratch: bool) -> list[str]:
    """The parameters the gradient steps move: the decoder (``trainable: decoder``), every network weight (``all``,
    and always from scratch). A structured model's θ never move here: they are identified (L-BFGS) before the steps."""
    if settings.trainable not in ("decoder", "all"):
        raise ValueError(f"trainable must be 'decoder' or 'all', got {settings.trainable!r}")
    prefix = "gnn." if isinstance(net, StructuredModel) else ""
    every = from_scratch or settings.trainable == "all"
    return [name for name, _ in net.named_parameters()
            if name.startswith(prefix) and (every or name.startswith(prefix + "decoder."))]


def adapt(model: PIGNN | StructuredModel, cfg: PredictorConfig, train_win: Windows, val_win: Windows, rod: RodParams | None,
          settings: AdaptSettings, from_scratch: bool = False) -> AdaptResult:
    """Fine-tune ``model`` (in place copy) on ``train_win`` (horizon >= rollout_steps), early-stopping on ``val_win``
    (horizon 10); returns the best weights (the start included)."""
    old_threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    t0 = time.perf_counter()
    try:
        torch.manual_seed(settings.seed)
        gen = torch.Generator().manual_seed(settings.seed)
        rng = np.random.default_rng(settings.seed)
        net = copy.deepcopy(model)
        net.eval()
        dt = net.dt_s
        S = len(train_win)
        if S == 0 or len(val_win) == 0:
            raise DataError("adaptation needs training and validation windows")
        hist_all = torch.as_tensor(train_win.history, dtype=torch.float32)
        ctrl_all = torch.as_tensor(train_win.controls, dtype=torch.float32)
        next_all = torch.as_tensor(train_win.future, dtype=torch.float32)
        seen_all = (torch.as_tensor(train_win.future_confidence, dtype=torch.float32)
                    if train_win.future_confidence is not None else torch.ones(next_all.shape[:3]))

        def val_cm() -> float:
            return mean_rollout_cm(net, val_win, dt)

        start = val_cm()
        best = (start, 0, copy.deepcopy(net.state_dict()))
        moving = set(trainable_names(net, settings, from_scratch))
        for name, p in net.named_parameters():
            p.requires_grad_(name in moving)
        params = [p for p in net.parameters() if p.requires_grad]
        anchor = {k: p.detach().clone() for k, p in net.named_parameters()}
        lr = settings.lr_scratch if from_scratch else settings.lr
        opt = torch.optim.Adam(params, lr=lr)
        log: list[dict] = [{"step": 0, "val_mean_cm": round(start, 4)}]
        order = rng.permutation(S)
        pos, step = 0, 0
        sums: dict[str, float] = {}
        for step in range(1, settings.steps + 1):
            if pos + settings.batch_size > S and pos > 0:
                order, pos = rng.permutation(S), 0
            for group in opt.param_groups:
                group["lr"] = lr * min(1.0, step / max(1, settings.warmup_steps))
            idx = torch.as_tensor(order[pos:pos + settings.batch_size])
            pos += settings.batch_size
            fig = adapt_step(net, opt, (hist_all[idx], ctrl_all[idx], next_all[idx], seen_all[idx]), rod, cfg,
                             mode=settings.mode, generator=gen, data_steps=settings.data_steps, anchor=anchor,
                             anchor_weight=0.0 if from_scratch else settings.anchor_weight)
            for k, v in fig.items():
                if v is not None:
                    sums[k] = sums.get(k, 0.0) + v
            if step % settings.eval_every == 0 or step == settings.steps:
                v = val_cm()
                entry = {"step": step, "val_mean_cm": round(v, 4)}
                entry.update({k: s / settings.eval_every for k, s in sums.items()})
                sums = {}
                log.append(entry)
                if v < best[0] - 1e-6:
                    best = (v, step, copy.deepcopy(net.state_dict()))
                elif step - best[1] >= settings.patience_steps:
                    break
        net.load_state_dict(best[2])
        for p in net.parameters():
            p.requires_grad_(True)
        net.eval()
        return AdaptResult(model=net, steps_run=step, best_step=best[1], best_val_cm=best[0], start_val_cm=start,
                           wall_s=time.perf_counter() - t0, log=log)
    finally:
        torch.set_num_threads(old_threads)


def held_out_figures(model, win: Windows, dt_s: float) -> dict:
    """err1_cm / err10_cm of ``model`` on held-out windows (horizon 10), rounded."""
    fig = rollout_errors(model, win, dt_s)
    return {"err1_cm": round(fig["err1_cm"], 4), "err10_cm": round(fig[f"err{VAL_HORIZON}_cm"], 4), "n_windows": fig["n_windows"]}


# ------------------------------------------------------------------------------------------ recordings and checks
def first_seconds(ds: FiberDataset, seconds: float, seed: int | None = None) -> FiberDataset:
    """The first ``seconds`` of a recording (trajectories in name order, the last one cut; pieces shorter than 3 states
    dropped), split again by trajectory (`split_names`, the recording's seed) — "S seconds of data" for adaptation."""
    budget = int(round(seconds / ds.meta.dt_s))
    kept: dict[str, Trajectory] = {}
    for name in sorted(ds.trajectories):
        if budget <= 0:
            break
        tr = ds.trajectories[name]
        T = min(tr.keypoints_m.shape[0], budget + 1)
        if T >= 3:
            cut = slice(0, T)
            kept[name] = Trajectory(keypoints_m=tr.keypoints_m[cut], keypoints_true_m=tr.keypoints_true_m[cut],
                                    controls=tr.controls[cut], gripper_pose=tr.gripper_pose[cut], fiber=tr.fiber,
                                    keypoint_confidence=None if tr.keypoint_confidence is None else tr.keypoint_confidence[cut],
                                    rollout=tr.rollout, file_id=tr.file_id, driven_nodes=tr.driven_nodes,
                                    rest_lengths_m=tr.rest_lengths_m, resampled_from_hz=tr.resampled_from_hz)
        budget -= T - 1
    groups = {n: tr.rollout for n, tr in kept.items() if tr.rollout}
    split = split_names(list(kept), ds.meta.seed if seed is None else seed, groups=groups)
    return FiberDataset(meta=ds.meta, trajectories=kept, split=split, path=ds.path, sha256=ds.sha256)


def data_windows(ds: FiberDataset, m: int, rollout_steps: int, train_parts=("train",), val_parts=("val",)) -> tuple[Windows, Windows]:
    """(training windows with ``rollout_steps`` recorded controls, validation windows of the 10-step rollout)."""
    train_names = [n for p in train_parts for n in ds.names(p)]
    val_names = [n for p in val_parts for n in ds.names(p)]
    return windows(ds, train_names, m, horizon=max(1, rollout_steps)), windows(ds, val_names, m, horizon=VAL_HORIZON)


def length_mismatch(model_fiber: dict, fiber_length_m: float, tol: float) -> str | None:
    """Why a model trained on ``model_fiber`` does not fit a fiber of ``fiber_length_m`` (None if it does)."""
    length = model_fiber.get("length_m")
    if not isinstance(length, (int, float)):
        return "its metadata names no training fiber length"
    if abs(float(length) - fiber_length_m) > tol * fiber_length_m:
        return f"it is trained on a {float(length):g} m fiber ('{model_fiber.get('name', '?')}'), the fiber is {fiber_length_m:g} m (±{tol:.0%})"
    return None


# ------------------------------------------------------------------------------------------ export
def adapted_metadata(model: PIGNN, base_metadata: dict, data_meta: DatasetMeta, fiber: dict, physics_used: bool,
                     provenance: dict, val_cm: float) -> dict:
    """The model file's metadata (`coiler.predictor.export.make_metadata`) for the NEW fiber, with ``adapt`` provenance."""
    config = copy.deepcopy(dict(base_metadata.get("config") or {}))
    config.setdefault("training", {}).setdefault("physics", {})["enabled"] = bool(physics_used)
    meta = replace(data_meta, fiber=dict(fiber))
    info = {"command": provenance.get("command", ""), "dataset_sha256": provenance.get("data_sha256", ""), "best_val_cm": val_cm}
    md = make_metadata(model, meta, config, info)
    md["adapt"] = dict(provenance)
    return md


# ------------------------------------------------------------------------------------------ one adaptation, end to end
def _cell(meta_like) -> str | None:
    return cell_name(meta_like.d, meta_like.n_u, list(meta_like.control_layout), meta_like.N)


def check_fit(base_meta: DatasetMeta, data_meta: DatasetMeta, fiber, model_path: Path, data_path, fiber_path,
              other_length: bool) -> None:
    """One-line `DataError` if the start model, the recording and the fiber file do not belong together: the model's
    cell (and N, d, n_u, dt) must be the recording's, the recording must be of the fiber's length, and the model must
    be trained on that length (within 5 %) unless ``other_length``."""
    if _cell(base_meta) != _cell(data_meta):
        raise DataError(f"{model_path}: a model for cell {_cell(base_meta)}, the recording {data_path} is of cell "
                        f"{_cell(data_meta)}: expected a start model of the recording's cell")
    for key in ("N", "d", "n_u"):
        if getattr(base_meta, key) != getattr(data_meta, key):
            raise DataError(f"{model_path}: model is built for {key} = {getattr(base_meta, key)}, the recording {data_path} "
                            f"has {key} = {getattr(data_meta, key)}")
    if abs(base_meta.dt_s - data_meta.dt_s) > 1e-9:
        raise DataError(f"{model_path}: model is built for dt_s = {base_meta.dt_s} s, the recording {data_path} has {data_meta.dt_s} s")
    why = length_mismatch(data_meta.fiber, fiber.length_m, LENGTH_REL_TOL)
    if why is not None:
        raise DataError(f"{data_path}: the recording does not fit the fiber {fiber_path}: {why.replace('it is trained on', 'it is of')}")
    why = length_mismatch(base_meta.fiber, fiber.length_m, LENGTH_REL_TOL)
    if why is not None and not other_length:
        raise DataError(f"{model_path}: a model for another length than the fiber {fiber_path}: {why}; start from a "
                        f"model of that length, or pass --other-length to adapt it to the new length on purpose")


def adapt_model(start_path: Path, fiber, fiber_path: Path, ds: FiberDataset, settings: AdaptSettings, *,
                from_scratch: bool = False, physics_only: bool = False, data_only: bool = False, other_length: bool = False,
                seconds_used: float | None = None, holdout: Windows | None = None, train_parts=("train",),
                val_parts=("val",), out: Path | None = None, command: str = "",
                manifest: bool = True) -> tuple[dict, PIGNN | StructuredModel]:
    """Adapt the start model (or a fresh network of its config) to ``fiber`` (a `FiberConfig`) from the recording ``ds``.

    Loss: the start's variant decides — a physics-informed start (and from scratch with its config) takes data +
    physics with the NEW fiber's RodParams; a no_physics start the data loss only; ``physics_only`` the physics loss
    alone (label-free), ``data_only`` the data loss alone whatever the start. A structured start first moves its rod
    to the recording (rest lengths from the data, θ re-identified: `structured_fit.refit_to_recording`), then
    fine-tunes its residual's decoder with the data loss (its physics is the rod, not a loss term); the unchanged start competes on validation with both, so the result is
    never worse there than the start. Figures before/after on ``holdout`` (default: the recording's test split, 10-step windows).
    With ``out`` the model is exported (TorchScript + provenance) and entered into ``out``'s folder manifest.
    Returns (figures, adapted model).
    """
    t0 = time.perf_counter()
    base, base_md = load_trainable(start_path)
    base_meta = meta_from_metadata(base_md)
    cfg = config_from_metadata(base_md, str(start_path))
    check_fit(base_meta, ds.meta, fiber, start_path, ds.path, fiber_path, other_length)
    if physics_only and data_only:
        raise DataError("physics-only and data-only adaptation exclude each other (pick one loss)")
    if physics_only and from_scratch:
        raise DataError("--physics-only adapts a trained start without labels; from scratch there is nothing to start "
                        "from (drop --physics-only or --from-scratch)")
    used = first_seconds(ds, seconds_used) if seconds_used is not None else ds
    m = base.m
    short = min_recording_message(used, m)
    if short is not None:
        raise DataError(short + (f" (after --seconds-used {seconds_used:g})" if seconds_used is not None else ""))
    train_win, val_win = data_windows(used, m, max(cfg.training.physics.rollout_steps, settings.data_steps), train_parts, val_parts)
    if holdout is None:
        holdout = windows(used, used.names("test"), m, horizon=VAL_HORIZON)
    structured = isinstance(base, StructuredModel)
    if structured and physics_only:
        raise DataError(f"{start_path}: a structured model's physics is its rod step, re-identified from the recording; "
                        f"the label-free physics loss is for pignn starts (drop --physics-only)")
    physics_start = not structured and bool(base_md.get("physics_loss", cfg.training.physics.enabled))
    mode = "physics" if physics_only else ("both" if physics_start and not data_only else "data")
    settings = copy.copy(settings)
    settings.mode = mode
    rod = rod_params_for(fiber.model_dump(mode="json"), cfg, ds.meta, where=f"fiber {fiber_path}") if mode != "data" else None
    refit = None
    if from_scratch:
        start = fresh_like(base, base_md, train_win, ds.meta, settings.seed)
    elif structured:
        start, refit = refit_to_recording(base, ds.meta, train_win, cfg, settings.seed)
    else:
        start = base
    before = held_out_figures(start if from_scratch else base, holdout, ds.meta.dt_s) if len(holdout) else None
    res = adapt(start, cfg, train_win, val_win, rod, settings, from_scratch=from_scratch)
    kept = "adapted" if res.best_step > 0 else "start"
    if refit is not None:  # the start before its refit competes too: a refit that fits validation worse is not kept
        base_val = mean_rollout_cm(base, val_win, ds.meta.dt_s)
        refit.update(val_mean_cm_start=round(base_val, 4), val_mean_cm_refit=round(res.start_val_cm, 4))
        kept = "start" if base_val <= res.best_val_cm else ("refit+adapted" if res.best_step > 0 else "refit")
        if kept == "start":
            res = AdaptResult(model=base, steps_run=res.steps_run, best_step=-1, best_val_cm=base_val,
                              start_val_cm=base_val, wall_s=res.wall_s, log=res.log)
    after = held_out_figures(res.model, holdout, ds.meta.dt_s) if len(holdout) else None
    start_name = "pignn" if physics_start else ("structured" if structured else "no_physics")
    fig = {"start": "scratch" if from_scratch else start_name, "kept": kept, "mode": mode,
           "base_model": str(start_path), "fiber": fiber.name, "fiber_file": str(fiber_path),
           "seconds_used_s": round(used.n_samples() * ds.meta.dt_s, 3), "train_windows": len(train_win),
           "val_windows": len(val_win), "holdout_windows": len(holdout),
           "before": before, "after": after, "steps": res.steps_run, "best_step": res.best_step,
           "val_mean_cm_start": round(res.start_val_cm, 4), "val_mean_cm_best": round(res.best_val_cm, 4),
           "adapt_wall_s": round(res.wall_s, 2)}
    if refit is not None:
        fig["refit"] = refit
    if before is not None:
        fig.update(err1_cm_before=before["err1_cm"], err10_cm_before=before["err10_cm"],
                   err1_cm_after=after["err1_cm"], err10_cm_after=after["err10_cm"])
    if out is not None:
        provenance = {"base_model": Path(start_path).name, "base_model_sha256": file_sha256(start_path),
                      "from_scratch": bool(from_scratch), "mode": mode, "fiber_file": str(fiber_path),
                      "fiber_sha256": file_sha256(fiber_path) if Path(fiber_path).is_file() else "",
                      "data": str(ds.path), "data_sha256": ds.sha256, "seconds_used_s": fig["seconds_used_s"],
                      "command": command, "seed": settings.seed, "steps": res.steps_run, "best_step": res.best_step,
                      "lr": settings.lr_scratch if from_scratch else settings.lr, "batch_size": settings.batch_size,
                      "val_mean_cm": round(res.best_val_cm, 4), "heldout": {"before": before, "after": after}, "kept": kept}
        if refit is not None:
            provenance["refit"] = {k: refit[k] for k in ("theta_initial", "theta_fitted", "length_m_before", "length_m_after")
                                   if k in refit}
        md = adapted_metadata(res.model, base_md, ds.meta, fiber.model_dump(mode="json"), mode != "data", provenance,
                              res.best_val_cm)
        path = export_torchscript(res.model, md, out)
        entry = write_manifest_entry(path) if manifest else None
        load_predictor(path, expect_N=md["N"], expect_d=md["d"], expect_dt_s=md["dt_s"])  # read-back (manifest sha256 too)
        fig.update(out=str(path), manifest_entry=entry)
    fig["wall_s"] = round(time.perf_counter() - t0, 2)
    return fig, res.model


SAMPLE_HZ = 10.0  # the collectors' sample rate (dt_s = 0.1 on the planar and two-arm rigs and the synthetic source)
SHORT_TRAJ_LEN = 50  # short recordings: trajectories of at most 5 s, so a 30 s recording splits 4 / 1 / 1 by trajectory


def short_recording_layout(seconds: float, traj_len: int = 100) -> tuple[int, int]:
    """(trajectories, transitions each) of an S-second recording at 10 Hz (`coiler collect --seconds`): S*10 transitions
    in n = max(3, ⌈S*10 / min(traj_len, 50)⌉) trajectories of ⌊S*10 / n⌋, so that it splits by trajectory into train /
    val / test (10 s: 3 × 33, one each; 30 s: 6 × 50, 4 / 1 / 1; 100 s: 20 × 50, 14 / 3 / 3)."""
    total = int(round(seconds * SAMPLE_HZ))
    n_traj = max(3, math.ceil(total / min(traj_len, SHORT_TRAJ_LEN)))
    per = total // n_traj
    if per < 3:
        raise ConfigError(f"--seconds: {seconds:g} s is {total} transitions at {SAMPLE_HZ:g} Hz; a recording needs >= 3 "
                          f"trajectories of >= 3 transitions (--seconds 0.9 or more; `coiler adapt` needs about 4 s)")
    return n_traj, per

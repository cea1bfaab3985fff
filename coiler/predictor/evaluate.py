"""Multi-step rollouts and the error figures of `coiler eval-model` (paper §5.1, eq 17).

Rollout: from a window's observed history X(t−m..t), apply the recorded controls u(t..t+H−1) and feed
each prediction X̂(t+k) = X̂(t+k−1) + Δt·Ẋ back into the history (open loop, as the MPC's prediction).
Errors are measured against the ground-truth keypoints (the perceived ones for real recordings):
- err_k: mean over keypoints of ‖X̂_i(t+k) − X_i(t+k)‖, in cm;
- E_p,k (eq 17): sum over keypoints of the squared distance, in cm².
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from coiler.predictor.dataset import Windows


class Batched(Protocol):
    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]: ...


def velocities(model: Batched, history: Tensor, control: Tensor) -> Tensor:
    """(B, N, d) velocities only: a model whose Jacobian costs extra (a sub-stepped structured model) offers
    ``velocities``; any other answers ``batched`` and the Jacobian is dropped. Rollouts need no Jacobian."""
    fn = getattr(model, "velocities", None)
    return fn(history, control) if fn is not None else model.batched(history, control)[0]


def predict_rollout(model: Batched, history: Tensor, controls: Tensor, dt_s: float) -> Tensor:
    """history (B, m+1, N, d), controls (B, H, n_u) → predicted states (B, H, N, d), each fed back into the history.

    Differentiable (training's rollout residual uses it); `rollout` is the batched, gradient-free version.
    """
    hist = history
    preds = []
    for k in range(controls.shape[1]):
        vel = velocities(model, hist, controls[:, k])
        nxt = hist[:, -1] + dt_s * vel.to(hist.dtype)
        preds.append(nxt)
        hist = torch.cat([hist[:, 1:], nxt.unsqueeze(1)], dim=1)
    return torch.stack(preds, dim=1)


@torch.no_grad()
def rollout(model: Batched, history: Tensor, controls: Tensor, dt_s: float, batch: int = 2048) -> Tensor:
    """history (S, m+1, N, d), controls (S, H, n_u) → predicted states (S, H, N, d)."""
    outs = [predict_rollout(model, history[a:a + batch], controls[a:a + batch], dt_s) for a in range(0, history.shape[0], batch)]
    return torch.cat(outs, dim=0)


def rollout_errors(model: Batched, win: Windows, dt_s: float, m: int | None = None) -> dict:
    """Figures of a model on windows (history may be longer than the model needs: the last m+1 are used).

    Returns err1_cm, errH_cm (H = horizon), Ep1_cm2, EpH_cm2 and the per-step mean error curve (cm).
    """
    hist = torch.as_tensor(win.history, dtype=torch.float32)
    if m is not None:
        hist = hist[:, -(m + 1):]
    pred = rollout(model, hist, torch.as_tensor(win.controls, dtype=torch.float32), dt_s).double().numpy()
    err = np.linalg.norm(pred - win.future_true, axis=-1)  # (S, H, N) m
    per_step_cm = 100.0 * err.mean(axis=(0, 2))
    ep_cm2 = 1e4 * (err**2).sum(axis=2).mean(axis=0)
    H = err.shape[1]
    return {"err1_cm": float(per_step_cm[0]), f"err{H}_cm": float(per_step_cm[-1]), "Ep1_cm2": float(ep_cm2[0]),
            f"Ep{H}_cm2": float(ep_cm2[-1]), "per_step_cm": [round(float(e), 4) for e in per_step_cm], "n_windows": int(err.shape[0])}


def mean_rollout_cm(model: Batched, win: Windows, dt_s: float) -> float:
    """The mean of the per-step rollout error curve (cm): the validation figure of training and adaptation."""
    return float(np.mean(rollout_errors(model, win, dt_s)["per_step_cm"]))


@torch.no_grad()
def deform_rollout(model: Batched, keypoints: np.ndarray, controls: np.ndarray, driven: list[int], m: int, dt_s: float) -> np.ndarray:
    """The source's protocol on whole recordings (DEFORM, Chen et al. 2024): (B, T, N, d) recorded states and (B, T, n_u)
    controls → (B, T, N, d) predicted states. The first m+1 states are given; from then on every prediction is fed back,
    and the driven markers are set from the recording at every step (open loop otherwise)."""
    rec = torch.as_tensor(keypoints, dtype=torch.float32)
    u = torch.as_tensor(controls, dtype=torch.float32)
    T = rec.shape[1]
    hist = rec[:, :m + 1]
    out = [rec[:, k] for k in range(m + 1)]
    idx = torch.as_tensor(list(driven), dtype=torch.long)
    for t in range(m, T - 1):
        vel = velocities(model, hist, u[:, t])
        nxt = hist[:, -1] + dt_s * vel.to(hist.dtype)
        nxt[:, idx] = rec[:, t + 1, idx]
        out.append(nxt)
        hist = torch.cat([hist[:, 1:], nxt.unsqueeze(1)], dim=1)
    return torch.stack(out, dim=1).double().numpy()


def deform_errors(model: Batched, ds, names: list[str], m: int) -> dict:
    """``deform_l1_cm``: the mean absolute error per coordinate over all markers (driven ones included, as the source
    scores them) and all predicted steps (m+1 .. T−1) of each whole recording ``names``, at the dataset's (the model's)
    rate, pooled over the recordings; plus the same per recording."""
    meta = ds.meta
    by_len: dict[int, list[str]] = {}
    for n in names:
        by_len.setdefault(ds.trajectories[n].keypoints_m.shape[0], []).append(n)
    per: dict[str, float] = {}
    total, count = 0.0, 0
    for T, group in by_len.items():
        if T < m + 2:
            continue
        kp = np.stack([ds.trajectories[n].keypoints_m for n in group])
        truth = np.stack([ds.trajectories[n].keypoints_true_m for n in group])
        u = np.stack([ds.trajectories[n].controls for n in group])
        pred = deform_rollout(model, kp, u, list(meta.driven_nodes), m, meta.dt_s)
        err = np.abs(pred[:, m + 1:] - truth[:, m + 1:])  # (B, T−m−1, N, d)
        for n, e in zip(group, err):
            per[n] = round(100.0 * float(e.mean()), 4)
        total += float(err.sum())
        count += err.size
    if count == 0:
        raise ValueError("no recording long enough for the deform protocol")
    return {"deform_l1_cm": 100.0 * total / count, "per_recording_cm": per, "n_recordings": len(per)}

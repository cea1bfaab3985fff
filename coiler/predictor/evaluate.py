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


def predict_rollout(model: Batched, history: Tensor, controls: Tensor, dt_s: float) -> Tensor:
    """history (B, m+1, N, d), controls (B, H, n_u) → predicted states (B, H, N, d), each fed back into the history.

    Differentiable (training's rollout residual uses it); `rollout` is the batched, gradient-free version.
    """
    hist = history
    preds = []
    for k in range(controls.shape[1]):
        vel, _ = model.batched(hist, controls[:, k])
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

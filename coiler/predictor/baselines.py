"""Trivial predictors, the floor any learned model must beat (batched torch callables, same contract as PIGNN.batched).

- `stay`: the keypoints stay put, Ẋ = 0.
- `constant_velocity`: each keypoint keeps its last observed velocity, Ẋ = (X(t) − X(t−1))/Δt.
Neither uses the control input; both return a zero Jacobian.
- `Ridge`: a linear one-step model fitted by ridge regression on a training split — X(t+1) − X(t) from
  [Δt·u, the last two displacements, the keypoints relative to the first driven one, 1] (a reference for the
  deform protocol: how far plain least squares gets; its Jacobian is exact, the model is linear in u).
"""

from __future__ import annotations

import torch
from torch import Tensor


class Stay:
    """Ẋ = 0."""

    def __init__(self, N: int, d: int, n_u: int):
        self.N, self.d, self.n_u = N, d, n_u

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        B = history.shape[0]
        return torch.zeros(B, self.N, self.d, dtype=history.dtype), torch.zeros(B, self.N * self.d, self.n_u, dtype=history.dtype)


class ConstantVelocity:
    """Ẋ = (X(t) − X(t−1))/Δt."""

    def __init__(self, N: int, d: int, n_u: int, dt_s: float):
        self.N, self.d, self.n_u, self.dt_s = N, d, n_u, dt_s

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        B = history.shape[0]
        vel = (history[:, -1] - history[:, -2]) / self.dt_s
        return vel, torch.zeros(B, self.N * self.d, self.n_u, dtype=history.dtype)


class Ridge:
    """Linear one-step predictor (see the module docstring), fitted on windows with history m = 2."""

    def __init__(self, weights: Tensor, N: int, d: int, anchor: int, dt_s: float):
        self.W, self.N, self.d, self.anchor, self.dt_s = weights, N, d, anchor, dt_s

    @staticmethod
    def features(history: Tensor, control: Tensor, anchor: int, dt_s: float) -> Tensor:
        B = history.shape[0]
        x = history[:, -1]
        return torch.cat([dt_s * control, (x - history[:, -2]).reshape(B, -1), (history[:, -2] - history[:, -3]).reshape(B, -1),
                          (x - x[:, anchor:anchor + 1]).reshape(B, -1), torch.ones(B, 1, dtype=x.dtype)], dim=1)

    @classmethod
    def fit(cls, history, controls, future, anchor: int, dt_s: float, reg: float = 1e-4) -> Ridge:
        """history (S, 3, N, d), controls (S, n_u), future (S, N, d) numpy arrays → the fitted model."""
        h = torch.as_tensor(history, dtype=torch.float64)
        X = cls.features(h, torch.as_tensor(controls, dtype=torch.float64), anchor, dt_s)
        Y = (torch.as_tensor(future, dtype=torch.float64) - h[:, -1]).reshape(h.shape[0], -1)
        W = torch.linalg.solve(X.T @ X + reg * torch.eye(X.shape[1], dtype=X.dtype), X.T @ Y)
        return cls(W, h.shape[2], h.shape[3], anchor, dt_s)

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        B = history.shape[0]
        X = self.features(history.double()[:, -3:], control.double(), self.anchor, self.dt_s)
        vel = (X @ self.W).view(B, self.N, self.d) / self.dt_s
        n_u = control.shape[1]
        jac = self.W[:n_u].T.unsqueeze(0).expand(B, self.N * self.d, n_u)  # d(Δx)/d(Δt·u) = d(vel)/du
        return vel.to(history.dtype), jac.to(history.dtype)

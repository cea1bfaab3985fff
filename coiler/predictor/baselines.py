"""Trivial predictors, the floor any learned model must beat (batched torch callables, same contract as PIGNN.batched).

- `stay`: the keypoints stay put, Ẋ = 0.
- `constant_velocity`: each keypoint keeps its last observed velocity, Ẋ = (X(t) − X(t−1))/Δt.
Neither uses the control input; both return a zero Jacobian.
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

"""The physics-structured predictor: Ẋ = rod step (θ identified from the data) + a learned graph-network residual.

Why: the loss-based PIGNN only *penalises* unphysical predictions; here the physics is *inside* the model
(`coiler.predictor.rod_step.RodStep`: fixed and driven markers, stretch, bending, gravity, damping, table friction),
so the network (`coiler.predictor.model.PIGNN`, the same family and layout) only learns what the rod misses
(unmodelled end clamps, rest curvature, contact, perception offsets).

Both parts are control-affine given the history — the rod step because its matrices are taken at the current
state, the network by its head — so J = J_rod + J_gnn is exact and comes out of the same forward pass.
Kinematic driven markers (recordings: the control IS their velocity) move exactly with it: the rod's rows there are
dropped and the network's (which prescribe them) kept. The same TorchScript methods as `PIGNN`: ``forward``,
``predict_with_jacobian``, ``batched``, ``step``.

Sub-stepping (`SubsteppedRod`, config ``model.structure.rod_rate_hz``): the rod can run n finer steps of Δt/n inside one
model step, so that fast motion (a 1 m/s whip of a held cable, which one implicit 10 Hz step damps away) is followed.
The composite step is no longer affine in u (each sub-step's matrices move with the state), so its Jacobian is taken
by forward differences of the composite step in double precision, in evaluation mode only (training never uses J).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from coiler.predictor.model import PIGNN, PredictorModule
from coiler.predictor.rod_step import RodStep

JACOBIAN_STEP = 1e-3  # forward-difference step of the sub-stepped rod's Jacobian (control units: m/s, rad/s)


class SubsteppedRod(nn.Module):
    """``substeps`` steps of a fine `RodStep` (its dt_s = Δt/substeps) as one model step of Δt: the same call as a
    RodStep (history (B, ≥2, N, d), control (B, n_u) → v (B, N, d) = (x(t+Δt) − x(t))/Δt, J (B, N·d, n_u)) and the same
    θ attributes, so identification, training and export use it unchanged.

    The fine rod starts from the model step's velocity, v(t) = (x(t) − x(t−Δt))/Δt (its history is x(t) − v·Δt/n,
    x(t)), and holds the control over the n sub-steps (a driven marker moves exactly u·Δt). J: forward differences of
    the composite step (step ``JACOBIAN_STEP``, positions in double precision) in evaluation mode; zeros in training
    mode, where no caller uses it (it would cost n_u extra rollouts per sample)."""

    def __init__(self, fine: RodStep, substeps: int):
        super().__init__()
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        self.fine = fine
        self.substeps = int(substeps)
        self.N, self.d, self.n_u = fine.N, fine.d, fine.n_u
        self.dt_s = fine.dt_s * self.substeps
        self.surface = fine.surface
        self.jacobian_step = JACOBIAN_STEP
        self.log_theta = fine.log_theta  # the same parameter: θ is fitted and stored once
        self.register_buffer("rest", fine.rest)  # shared with the fine rod (checkpoints find "rod.rest" as before)
        self.register_buffer("free_dof", fine.free_dof, persistent=False)
        self.register_buffer("log_lo", fine.log_lo, persistent=False)
        self.register_buffer("log_hi", fine.log_hi, persistent=False)

    def theta(self) -> Tensor:
        return self.fine.theta()

    @torch.jit.export
    def theta_dict(self) -> dict[str, float]:
        return self.fine.theta_dict()

    def advance(self, x: Tensor, v: Tensor, control: Tensor) -> Tensor:
        """x (B, N, d), v (B, N, d) float64 at t → x(t + Δt) (B, N, d) float64 after the n fine steps."""
        h = self.fine.dt_s
        prev = x - h * v
        for _ in range(self.substeps):
            vel, _ = self.fine(torch.stack([prev, x], dim=1), control)
            prev, x = x, x + h * vel.to(torch.float64)
        return x

    def velocity(self, history: Tensor, control: Tensor) -> Tensor:
        """The composite step's velocity (B, N, d) only: what a forward pass and a rollout need."""
        x = history[:, -1].to(torch.float64)
        v = (x - history[:, -2].to(torch.float64)) / self.dt_s
        return ((self.advance(x, v, control.to(torch.float64)) - x) / self.dt_s).to(torch.float32)

    def forward(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        B = history.shape[0]
        Nd = self.N * self.d
        if self.training:
            return self.velocity(history, control), torch.zeros(B, Nd, self.n_u, dtype=torch.float32, device=history.device)
        x = history[:, -1].to(torch.float64)
        v = (x - history[:, -2].to(torch.float64)) / self.dt_s
        u = control.to(torch.float64)
        k = self.n_u + 1  # the sample and its n_u perturbed controls in one batch
        eye = torch.eye(self.n_u, dtype=torch.float64, device=history.device) * self.jacobian_step
        uu = (u.unsqueeze(1) + torch.cat([torch.zeros_like(eye[:1]), eye], dim=0).unsqueeze(0)).reshape(B * k, self.n_u)
        xx = x.unsqueeze(1).expand(B, k, self.N, self.d).reshape(B * k, self.N, self.d)
        vv = v.unsqueeze(1).expand(B, k, self.N, self.d).reshape(B * k, self.N, self.d)
        vel = ((self.advance(xx, vv, uu) - xx) / self.dt_s).view(B, k, Nd)
        jac = ((vel[:, 1:] - vel[:, :1]) / self.jacobian_step).transpose(1, 2)
        return vel[:, 0].view(B, self.N, self.d).to(torch.float32), jac.to(torch.float32)


class StructuredModel(PredictorModule):
    """rod (RodStep, or SubsteppedRod) + gnn (PIGNN residual); layout attributes mirror the PIGNN's (N, d, n_u, m, dt_s)."""

    __jit_unused_properties__ = ["free_mask", "out_std"]

    def __init__(self, rod: RodStep | SubsteppedRod, gnn: PIGNN):
        super().__init__()
        if (rod.N, rod.d, rod.n_u) != (gnn.N, gnn.d, gnn.n_u) or abs(rod.dt_s - gnn.dt_s) > 1e-12:
            raise ValueError("rod step and residual network need the same layout (N, d, n_u, dt_s)")
        self.rod = rod
        self.gnn = gnn
        self.N, self.d, self.n_u, self.m, self.dt_s = gnn.N, gnn.d, gnn.n_u, gnn.m, gnn.dt_s
        self.use_linear_prior = False
        self.residual_on = True

    @property
    def free_mask(self) -> Tensor:
        return self.gnn.free_mask

    @property
    def out_std(self) -> Tensor:
        return self.gnn.out_std

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        """history (B, m+1, N, d) m, control (B, n_u) → velocities (B, N, d) m/s, Jacobian (B, N*d, n_u)."""
        v_rod, j_rod = self.rod(history, control)
        if not self.residual_on:
            return v_rod, j_rod
        v_res, j_res = self.gnn.batched(history, control)
        keep = self.gnn.kin_keep  # (N, 1): 0 on kinematic driven markers (the network prescribes them exactly)
        rows = keep.expand(self.N, self.d).reshape(1, self.N * self.d, 1)
        return v_rod * keep.view(1, self.N, 1) + v_res, j_rod * rows + j_res


class SubsteppedStructuredModel(StructuredModel):
    """A structured model whose rod is a `SubsteppedRod`: ``forward`` (velocities only) skips the rod's Jacobian, which
    costs n_u extra sub-stepped rollouts; ``predict_with_jacobian`` and ``batched`` compute it."""

    def velocities(self, history: Tensor, control: Tensor) -> Tensor:
        """(B, N, d) the velocities of ``batched`` without its Jacobian (rollouts, `coiler.predictor.evaluate`)."""
        v = self.rod.velocity(history, control)
        if self.residual_on:
            v_res, _ = self.gnn.batched(history, control)
            v = v * self.gnn.kin_keep.view(1, self.N, 1) + v_res
        return v

    def forward(self, history: Tensor, control: Tensor) -> Tensor:
        self._check(history, control)
        return self.velocities(history.to(torch.float32).unsqueeze(0), control.to(torch.float32).unsqueeze(0))[0]


def structured_model(rod: RodStep | SubsteppedRod, gnn: PIGNN) -> StructuredModel:
    """The structured model for this rod: `SubsteppedStructuredModel` around a sub-stepped rod, else `StructuredModel`."""
    return SubsteppedStructuredModel(rod, gnn) if isinstance(rod, SubsteppedRod) else StructuredModel(rod, gnn)

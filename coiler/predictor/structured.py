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
"""

from __future__ import annotations

from torch import Tensor

from coiler.predictor.model import PIGNN, PredictorModule
from coiler.predictor.rod_step import RodStep


class StructuredModel(PredictorModule):
    """rod (RodStep) + gnn (PIGNN residual); layout attributes mirror the PIGNN's (N, d, n_u, m, dt_s)."""

    __jit_unused_properties__ = ["free_mask", "out_std"]

    def __init__(self, rod: RodStep, gnn: PIGNN):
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

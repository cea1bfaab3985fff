"""The PIGNN network (paper §4.1, after Sanchez-Gonzalez et al., "Learning to Simulate"), TorchScript-ready.

Ẋ(t) = f(X(t−m:t), R(t)) with a **control-affine head**: Ẋ = f(X) + G(X)·u. Why: the MPC linearises
X(k+1) = X(k) + Δt·(f0 + J·(u − u_ref)); with this head J = G(X) is exact and comes out of the same
forward pass (no autograd, no finite differences: ~1 ms total on one thread). The cost is that u enters
linearly given the state; the state dependence (history, shape, contacts) stays fully nonlinear. The
paper's "control-input node" is kept as a graph node (one per driven keypoint, joined to it), carrying
the driven keypoint's recent motion; the *current* control acts through G.

Graph (dense, masked — N is small, so an N'×N' adjacency is cheaper than index lists and scripts cleanly):
- nodes: the N keypoints + G control nodes (N' = N + G). Node features: the last m velocities
  (X(t−k+1) − X(t−k))/Δt normalised by a training-set scale, a node-type one-hot (free, fixed, driven,
  control) and the arc-length index i/(N−1). No absolute positions: translation invariant.
- edges i←j: chain neighbours always, control node ↔ its driven keypoint always (↔ every keypoint with
  ``control_edges_all``: for cables held at both ends, whose shape follows the ends' poses), and keypoint pairs
  closer than ``radius_spacings`` × the current mean marker spacing (the paper's "connection radius",
  expressed relative to the spacing so it transfers to fibers of another length). Edge features: the
  relative displacement x_j − x_i and distance (normalised by the training mean spacing), a chain flag and
  the signed index difference.
- encode (MLPs) → K message-passing steps with residual updates (eq 4):
  e_ij ← e_ij + φ_e(e_ij, v_i, v_j); v_i ← v_i + φ_v(v_i, Σ_j e_ij) → optional self-attention step
  over all nodes (residual) → decode per keypoint: f_i ∈ R^d and G_i ∈ R^{d×n_u}.
- Ẋ_i = σ_v (f_i + G_i (u / σ_u)); fixed keypoints are zeroed exactly. A *kinematic* driven keypoint (control group
  kind ``marker_velocity``: the inputs are that marker's own velocity, as in real recordings) moves exactly with its
  control, Ẋ_i = u_group, J rows = identity — the recording prescribes it, nothing is learnt for it.
- ``linear_prior``: Ẋ also gets a fixed linear one-step model fitted by ridge regression on the training split
  (`coiler.predictor.baselines.Ridge`), so the network learns what least squares leaves (still control-affine).
- arc-length feature: ``arc_fraction`` (from the data's rest lengths, irregular spacing) or, if not given, i/(N−1). σ_v, σ_u, σ_x: normalisation
  statistics, registered buffers (they travel inside the file).
Integration (eq 1): X(t+1) = X(t) + Δt·Ẋ(t).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

N_TYPES = 4  # free keypoint, fixed keypoint, driven keypoint, control node


class MLP(nn.Module):
    """Linear → ReLU → … → Linear (+ optional LayerNorm on the output), as in Learning to Simulate."""

    def __init__(self, n_in: int, n_hidden: int, n_out: int, layers: int = 2, layer_norm: bool = True):
        super().__init__()
        mods: list[nn.Module] = []
        width = n_in
        for _ in range(layers - 1):
            mods += [nn.Linear(width, n_hidden), nn.ReLU()]
            width = n_hidden
        mods.append(nn.Linear(width, n_out))
        self.net = nn.Sequential(*mods)
        self.norm = nn.LayerNorm(n_out) if layer_norm else nn.Identity()

    def forward(self, x: Tensor) -> Tensor:
        return self.norm(self.net(x))


class EdgeUpdate(nn.Module):
    """φ_e(e_ij, v_i, v_j) with the first layer split so the (B, N', N', 3H) concatenation is never built.

    No LayerNorm on edges (it is the costliest op on the dense edge tensor); node latents keep theirs.
    """

    def __init__(self, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.w_e = nn.Linear(hidden, hidden)
        self.w_ij = nn.Linear(hidden, 2 * hidden, bias=False)
        self.out = nn.Linear(hidden, hidden)

    def forward(self, e: Tensor, v: Tensor) -> Tensor:
        vij = self.w_ij(v)
        h = self.w_e(e) + vij[..., : self.hidden].unsqueeze(2) + vij[..., self.hidden:].unsqueeze(1)
        return self.out(torch.relu(h))


class NodeUpdate(nn.Module):
    """φ_v(v_i, Σ_j e_ij)."""

    def __init__(self, hidden: int):
        super().__init__()
        self.mlp = MLP(2 * hidden, hidden, hidden)

    def forward(self, v: Tensor, agg: Tensor) -> Tensor:
        return self.mlp(torch.cat([v, agg], dim=-1))


class SelfAttention(nn.Module):
    """One single-head self-attention step over all nodes (residual, after message passing)."""

    def __init__(self, hidden: int):
        super().__init__()
        self.q = nn.Linear(hidden, hidden, bias=False)
        self.k = nn.Linear(hidden, hidden, bias=False)
        self.v = nn.Linear(hidden, hidden, bias=False)
        self.o = nn.Linear(hidden, hidden)
        self.norm = nn.LayerNorm(hidden)
        self.scale = 1.0 / math.sqrt(hidden)

    def forward(self, x: Tensor) -> Tensor:
        att = torch.softmax(torch.matmul(self.q(x), self.k(x).transpose(1, 2)) * self.scale, dim=-1)
        return self.norm(self.o(torch.matmul(att, self.v(x))))


class PredictorModule(nn.Module):
    """The single-sample TorchScript methods every predictor network exports (forward, predict_with_jacobian, step), on top
    of its ``batched(history (B, m+1, N, d), control (B, n_u)) -> (velocities (B, N, d), J (B, N*d, n_u))``; a subclass
    sets N, d, n_u, m (history states besides the current one) and dt_s (s)."""

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def _check(self, history: Tensor, control: Tensor) -> None:
        if history.dim() != 3 or history.shape[0] != self.m + 1 or history.shape[1] != self.N or history.shape[2] != self.d:
            raise ValueError("history must have shape (m+1, N, d) = (" + str(self.m + 1) + ", " + str(self.N) + ", " + str(self.d) + ")")
        if control.dim() != 1 or control.shape[0] != self.n_u:
            raise ValueError("control must have shape (n_u,) = (" + str(self.n_u) + ",)")

    def forward(self, history: Tensor, control: Tensor) -> Tensor:
        """history (m+1, N, d) metres oldest first, control (n_u,) → velocities (N, d) m/s (table frame)."""
        self._check(history, control)
        vel, _ = self.batched(history.to(torch.float32).unsqueeze(0), control.to(torch.float32).unsqueeze(0))
        return vel[0]

    @torch.jit.export
    def predict_with_jacobian(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        """(velocities (N, d) m/s, J = ∂Ẋ/∂u (N*d, n_u)) in one pass; exact when the model is control-affine (every model here is)."""
        self._check(history, control)
        vel, jac = self.batched(history.to(torch.float32).unsqueeze(0), control.to(torch.float32).unsqueeze(0))
        return vel[0], jac[0]

    @torch.jit.export
    def step(self, history: Tensor, control: Tensor) -> Tensor:
        """X(t+1) = X(t) + Δt·Ẋ(t) (eq 1) → (N, d) metres."""
        return history[-1].to(torch.float32) + self.dt_s * self.forward(history, control)


class PIGNN(PredictorModule):
    """Graph network predicting keypoint velocities (N, d) m/s and their Jacobian w.r.t. the control.

    Layout arguments are data (from the dataset): N keypoints in d dims, n_u control inputs, history m,
    dt_s, fixed_nodes, and per control group the driven keypoint ``driven_nodes[g]``.
    """

    def __init__(self, N: int, d: int, n_u: int, m: int, dt_s: float, fixed_nodes: list[int], driven_nodes: list[int],
                 hidden: int = 48, message_steps: int = 3, attention: bool = True, radius_spacings: float = 2.5,
                 kinematic_inputs: list[list[int]] | None = None, arc_fraction: list[float] | None = None,
                 control_edges_all: bool = False, linear_prior: bool = False):
        super().__init__()
        self.N, self.d, self.n_u, self.m = N, d, n_u, m
        self.G = len(driven_nodes)
        self.M = N + self.G
        self.dt_s = float(dt_s)
        self.radius_spacings = float(radius_spacings)
        self.use_attention = attention
        M = self.M
        types = torch.zeros(M, dtype=torch.long)
        for i in driven_nodes:
            types[i] = 2
        for i in fixed_nodes:
            types[i] = 1
        types[N:] = 3
        onehot = torch.nn.functional.one_hot(types, N_TYPES).float()
        arc = torch.zeros(M, 1)
        if arc_fraction is not None:
            if len(arc_fraction) != N:
                raise ValueError("arc_fraction needs N values")
            arc[:N, 0] = torch.tensor([float(a) for a in arc_fraction], dtype=torch.float32)
        else:
            arc[:N, 0] = torch.arange(N, dtype=torch.float32) / max(N - 1, 1)
        for g, i in enumerate(driven_nodes):
            arc[N + g, 0] = arc[i, 0]
        self.register_buffer("node_static", torch.cat([onehot, arc], dim=1))  # (M, 5)
        base = torch.zeros(M, M)
        for i in range(N - 1):
            base[i, i + 1] = 1.0
            base[i + 1, i] = 1.0
        chain = base.clone()
        for g, i in enumerate(driven_nodes):
            base[N + g, i] = 1.0
            base[i, N + g] = 1.0
            if control_edges_all:  # every keypoint sees every driven marker (its displacement from each end)
                base[N + g, :N] = 1.0
                base[:N, N + g] = 1.0
        self.register_buffer("base_adj", base)
        idx = torch.cat([torch.arange(N, dtype=torch.float32), torch.tensor([float(i) for i in driven_nodes])])
        index_diff = (idx.view(1, M) - idx.view(M, 1)) / max(N - 1, 1)
        self.register_buffer("edge_static", torch.stack([chain, index_diff], dim=-1))  # (M, M, 2)
        kp_pair = torch.zeros(M, M)
        kp_pair[:N, :N] = 1.0 - torch.eye(N)
        self.register_buffer("kp_pair", kp_pair)
        self.register_buffer("driven_index", torch.tensor(list(driven_nodes), dtype=torch.long))
        free = torch.ones(N, 1)
        for i in fixed_nodes:
            free[i, 0] = 0.0
        self.register_buffer("free_mask", free)
        # kinematic driven keypoints: velocity = their control group (non-persistent: derived from the layout, so
        # checkpoints of models without them load unchanged)
        kin = torch.zeros(N, 1)
        select = torch.zeros(N * d, n_u)
        kinematic_inputs = kinematic_inputs or [[] for _ in driven_nodes]
        if len(kinematic_inputs) != len(driven_nodes):
            raise ValueError("kinematic_inputs needs one entry (possibly empty) per driven node")
        for node, inputs in zip(driven_nodes, kinematic_inputs):
            if inputs:
                if len(inputs) != d:
                    raise ValueError("a kinematic driven node needs d control inputs (its velocity)")
                kin[node, 0] = 1.0
                for a, k in enumerate(inputs):
                    select[node * d + a, int(k)] = 1.0
        self.has_kinematic = bool(kin.sum() > 0)
        self.register_buffer("kin_keep", 1.0 - kin, persistent=False)
        self.register_buffer("kin_select", select, persistent=False)
        # normalisation statistics (set by `set_normalisation` from the training split)
        self.register_buffer("vel_std", torch.ones(1))
        self.register_buffer("spacing_m", torch.ones(1))
        self.register_buffer("u_std", torch.ones(n_u))
        self.register_buffer("out_std", torch.ones(1))
        # optional linear prior (set by `set_linear_prior`, fitted on the training split): the network learns the rest
        self.use_linear_prior = bool(linear_prior)
        n_feat = n_u + 3 * N * d + 1
        # persistent only when used, so checkpoints of models without a prior load unchanged
        self.register_buffer("prior_W", torch.zeros(n_feat if linear_prior else 0, N * d), persistent=bool(linear_prior))
        self.prior_anchor = int(driven_nodes[0]) if driven_nodes else 0

        H = hidden
        self.node_encoder = MLP(m * d + N_TYPES + 1, H, H)
        self.edge_encoder = MLP(d + 3, H, H)
        self.edge_updates = nn.ModuleList([EdgeUpdate(H) for _ in range(message_steps)])
        self.node_updates = nn.ModuleList([NodeUpdate(H) for _ in range(message_steps)])
        self.attention = SelfAttention(H)
        self.decoder = MLP(H, H, d + d * n_u, layer_norm=False)

    def set_normalisation(self, vel_std: float, spacing_m: float, u_std: Tensor, out_std: float) -> None:
        """Store training-set statistics in the buffers (scales must be > 0)."""
        self.vel_std.fill_(max(float(vel_std), 1e-6))
        self.spacing_m.fill_(max(float(spacing_m), 1e-6))
        self.u_std.copy_(torch.clamp(u_std.to(self.u_std), min=1e-6))
        self.out_std.fill_(max(float(out_std), 1e-6))

    def set_linear_prior(self, weights: Tensor) -> None:
        """Store the fitted prior (n_u + 3·N·d + 1, N·d) (`coiler.predictor.baselines.Ridge` features, history m >= 2)."""
        self.prior_W.copy_(weights.to(self.prior_W))

    def batched(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        """history (B, m+1, N, d) m, control (B, n_u) → velocities (B, N, d) m/s, Jacobian (B, N*d, n_u)."""
        B = history.shape[0]
        N, d, M = self.N, self.d, self.M
        x = history[:, -1]
        vel = (history[:, 1:] - history[:, :-1]) / self.dt_s / self.vel_std  # (B, m, N, d)
        vel = vel.permute(0, 2, 1, 3).reshape(B, N, self.m * d)
        vel = torch.cat([vel, vel.index_select(1, self.driven_index)], dim=1)  # (B, M, m*d)
        pos = torch.cat([x, x.index_select(1, self.driven_index)], dim=1)  # (B, M, d)
        node_in = torch.cat([vel, self.node_static.unsqueeze(0).expand(B, M, self.node_static.shape[1])], dim=-1)
        rel = pos.unsqueeze(1) - pos.unsqueeze(2)  # [b, i, j] = x_j - x_i
        dist = torch.sqrt((rel * rel).sum(-1) + 1e-12)  # (B, M, M)
        seg = x[:, 1:] - x[:, :-1]
        spacing = torch.sqrt((seg * seg).sum(-1) + 1e-12).mean(dim=1).view(B, 1, 1)
        near = (dist < self.radius_spacings * spacing).to(x.dtype) * self.kp_pair
        adj = torch.clamp(near + self.base_adj, max=1.0)  # (B, M, M)
        edge_in = torch.cat([rel / self.spacing_m, (dist / self.spacing_m).unsqueeze(-1),
                             self.edge_static.unsqueeze(0).expand(B, M, M, 2)], dim=-1)
        v = self.node_encoder(node_in)
        e = self.edge_encoder(edge_in)
        mask = adj.unsqueeze(-1)
        for edge_update, node_update in zip(self.edge_updates, self.node_updates):
            e = e + edge_update(e, v)
            agg = (e * mask).sum(dim=2)
            v = v + node_update(v, agg)
        if self.use_attention:
            v = v + self.attention(v)
        out = self.decoder(v[:, :N])  # (B, N, d + d*n_u)
        f = out[..., :d]
        g = out[..., d:].reshape(B, N, d, self.n_u)
        u = control / self.u_std  # (B, n_u)
        scale = self.out_std * self.free_mask.view(1, N, 1)
        velocity = scale * (f + torch.matmul(g, u.view(B, 1, self.n_u, 1)).squeeze(-1))
        jac = (scale.unsqueeze(-1) * g / self.u_std.view(1, 1, 1, self.n_u)).reshape(B, N * d, self.n_u)
        if self.use_linear_prior:  # Ẋ += [Δt·u, Δx(t), Δx(t−1), x − x_anchor, 1]·W / Δt (linear in u: J += W_u^T)
            a = self.prior_anchor
            feat = torch.cat([self.dt_s * control, (x - history[:, -2]).reshape(B, N * d),
                              (history[:, -2] - history[:, -3]).reshape(B, N * d),
                              (x - x[:, a:a + 1]).reshape(B, N * d), torch.ones(B, 1, dtype=x.dtype)], dim=1)
            velocity = velocity + torch.matmul(feat, self.prior_W).reshape(B, N, d) / self.dt_s
            jac = jac + self.prior_W[:self.n_u].t().unsqueeze(0)
        if self.has_kinematic:
            prescribed = torch.matmul(control, self.kin_select.t()).reshape(B, N, d)
            velocity = velocity * self.kin_keep.view(1, N, 1) + prescribed
            keep_rows = self.kin_keep.expand(N, d).reshape(1, N * d, 1)
            jac = jac * keep_rows + self.kin_select.unsqueeze(0)
        return velocity, jac


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())

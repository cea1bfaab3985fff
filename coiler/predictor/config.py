"""Predictor configs (YAML in configs/predictor/): the network's shape and how it is trained."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from coiler.core.config import StrictModel


class StructureConfig(StrictModel):
    """The physics-structured variant (`coiler.predictor.structured`): a rod step with identified θ + the network as a
    residual. Initial θ are per unit mass per length ρA; unset: from the dataset's fiber if it gives EI and ρA (E/ρ for
    stretch), else the generic guesses below — then identified from the training data."""

    enabled: bool = Field(default=False, description="build the structured model (set by `coiler train --variants structured`)")
    fit: Literal["fit_then_joint", "joint", "fit_frozen"] = Field(default="fit_then_joint", description="identify θ on the rod alone first, then train θ with the residual; or train both jointly from the initial θ; or fit θ and keep it fixed")
    fit_iterations: int = Field(default=60, ge=0, le=100000, description="L-BFGS function evaluations of the θ fit (rod alone)")
    fit_windows: int = Field(default=512, ge=1, le=100000, description="training windows (seeded subsample) the θ fit uses")
    fit_rollout_steps: int = Field(default=3, ge=1, le=20, description="steps of the rod's own rollout in the θ fit")
    theta_lr: float = Field(default=1e-2, ge=0.0, description="Adam learning rate of log θ while training jointly with the residual")
    bending_m4_s2: float | None = Field(default=None, gt=0.0, description="initial EI/ρA (m⁴/s²); unset: fiber, else 1e-3")
    stretch_m2_s2: float = Field(default=1e4, gt=0.0, description="initial EA/ρA (m²/s²): 1e4 keeps strains < 0.1 % under 10 m²/s² loads")
    damping_1_s: float = Field(default=0.5, gt=0.0, description="initial viscous damping per unit mass (1/s)")
    friction: float | None = Field(default=None, gt=0.0, description="initial table friction μ (planar cell only); unset: fiber's, else 0.3")
    v_eps_m_s: float = Field(default=5e-3, gt=0.0, description="Coulomb regularisation of the table friction (m/s)")
    implicitness: float = Field(default=1.0, ge=0.5, le=1.0, description="α of the linearly implicit rod step: 1 backward Euler, 0.5 implicit midpoint (coiler.predictor.rod_step)")
    rod_rate_hz: float = Field(default=0.0, ge=0.0, le=10000.0, description="0: one rod step per model step; else the rod runs at this rate inside each model step, n = round(rate · Δt) sub-steps (100 at the loop's 10 Hz: 10; on 100 Hz data: 1), so fast motion is followed (coiler.predictor.structured.SubsteppedRod)")
    clamp_rotation: bool = Field(default=False, description="a gripper twist's rotation also moves the marker next to the held one (v + ω × r: the fiber is clamped in the gripper), so the rod step answers the twist's ω; off: ω acts only through the residual")


class ModelConfig(StrictModel):
    """Shape of the PIGNN (see `coiler.predictor.model`). N, d, n_u and the node layout come from the data."""

    history: int = Field(default=2, ge=1, le=10, description="m: the model sees the last m+1 keypoint states (m velocities)")
    hidden: int = Field(default=32, ge=8, le=256, description="latent width H of nodes and edges")
    message_steps: int = Field(default=3, ge=1, le=10, description="K message-passing steps (residual, eq 4)")
    attention: bool = Field(default=True, description="one self-attention step over the node latents after message passing")
    radius_spacings: float = Field(default=2.5, gt=0.0, le=50.0, description="connection radius in units of the current mean keypoint spacing")
    control_edges_all: bool = Field(default=False, description="join every control node to every keypoint (not only to its driven keypoint)")
    linear_prior: bool = Field(default=False, description="add a linear one-step model fitted by ridge regression on the training split; the network learns the rest (needs history >= 2)")
    structure: StructureConfig = Field(default_factory=StructureConfig, description="physics-structured variant: rod step + residual network")


class PhysicsConfig(StrictModel):
    """The physics-informed term (see `coiler.predictor.physics_loss`)."""

    enabled: bool = Field(default=True, description="add Loss_p with gradient-norm balancing (eqs 13-15); false = 'w/o physical'")
    warmup_epochs: int = Field(default=3, ge=0, description="data-only epochs first (the paper trains the GNN, then adds physics)")
    residual: Literal["absolute", "incremental", "rollout"] = Field(default="rollout", description="rod residual form (coiler.predictor.physics_loss): the force balance at t+1; its change from t to t+1 (needs history >= 2); or that change along a predicted rollout, past the observed state (physics_loss_rollout)")
    transverse_weight: float = Field(default=1.0, ge=0.0, description="weight of the transverse (bending, tension, friction) residual inside Loss_p")
    tolerance_rho_a_g: float = Field(default=3.0, ge=0.0, description="model-error allowance: extra dead-zone radius of the transverse residual, in units of the weight per length ρAg")
    end_margin_nodes: int = Field(default=0, ge=0, le=10, description="leave interior nodes within this many marker spacings of a driven node out of the transverse residual (rollout form)")
    rollout_steps: int = Field(default=3, ge=2, le=10, description="R: predicted steps of the 'rollout' residual (evaluated at t+2..t+R)")
    damping_n_s_m2: float = Field(default=0.0, ge=0.0, description="viscous damping per length c in the residual (N·s/m²)")
    v_eps_m_s: float = Field(default=2e-3, gt=0.0, description="Coulomb regularisation / stick threshold (m/s)")
    strain_ref: float = Field(default=0.01, gt=0.0, description="strain change counted as one unit of axial residual")
    axial_weight: float = Field(default=1.0, ge=0.0, description="weight of the inextensibility residual inside Loss_p")
    eps: float = Field(default=1e-8, gt=0.0, description="ε of eq 14")
    clamp_tolerance_rho_a_g: float | None = Field(default=None, ge=0.0, description="the model-error allowance at a clamp's neighbour (the rows clamp_tangents adds), × ρAg; null = tolerance_rho_a_g")
    clamp_tangents: bool = Field(default=False, description="clamp boundary conditions: each clamped end's tangent (a driven end's tool orientation from the recorded gripper_pose, a fixed end's constant one) closes the residual's stencil at the clamp's neighbour, whose row then joins the residual (coiler.predictor.clamps); false = the rows next to the ends are dropped")
    physics_share: float = Field(default=0.5, gt=0.0, le=0.5, description="the physics part's share of the combined gradient's size: eq 14's α, β make the two weighted gradients equally long (0.5, the paper); below 0.5 β is scaled by share/(1 − share), so a nearly satisfied physics term (its gradient from a few violating samples) cannot steer half of every step (coiler.predictor.physics_loss.balance_weights)")


class TrainConfig(StrictModel):
    """Training schedule. Defaults train a model on CPU in minutes on 10 000 samples."""

    seed: int = Field(default=0, description="fixes initial weights, batch order and training noise")
    epochs: int = Field(default=14, ge=1, le=10000, description="maximum epochs")
    batch_size: int = Field(default=64, ge=1, le=4096)
    lr: float = Field(default=1e-3, gt=0.0, description="Adam learning rate at the start")
    lr_final: float = Field(default=1e-4, gt=0.0, description="learning rate at the last epoch (exponential decay)")
    patience: int = Field(default=4, ge=1, description="early stopping: epochs without validation improvement")
    noise_std_m: float = Field(default=3e-4, ge=0.0, description="random-walk input noise on the history (last state's std, m)")
    val_horizon: int = Field(default=10, ge=1, description="validation metric: mean keypoint error over this many rollout steps")
    data_fraction: float = Field(default=1.0, gt=0.0, le=1.0, description="use this fraction of the training trajectories")
    scale_epochs: bool = Field(default=True, description="count epochs, warm-up and patience in passes over the FULL training split: with data_fraction f each is multiplied by 1/f (capped by max_epochs), so a run on less data takes as many gradient steps")
    max_epochs: int = Field(default=200, ge=1, le=100000, description="cap of the scaled epoch count")
    threads: int = Field(default=1, ge=1, le=8, description="torch intra-op threads while training")
    data_rollout_steps: int = Field(default=1, ge=1, le=100, description="Loss_d over the network's own K-step rollout under the recorded controls (1: the one-step loss of the paper, eq 11); long recorded rollouts (the deform protocol) need K > 1")
    val_metric: Literal["rollout", "deform"] = Field(default="rollout", description="early stopping on the val split's mean 1..val_horizon-step rollout error, or on deform_l1_cm over its whole recordings (coiler.predictor.evaluate.deform_errors)")
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)


def epoch_schedule(tc: TrainConfig) -> tuple[int, int, int]:
    """(epochs, physics warm-up epochs, patience) of a run, after ``scale_epochs`` (see TrainConfig)."""
    if not tc.scale_epochs or tc.data_fraction >= 1.0:
        return tc.epochs, tc.physics.warmup_epochs, tc.patience
    k = min(1.0 / tc.data_fraction, tc.max_epochs / tc.epochs)
    k = max(k, 1.0)
    return max(1, round(tc.epochs * k)), round(tc.physics.warmup_epochs * k), max(1, round(tc.patience * k))


class PredictorConfig(StrictModel):
    """A configs/predictor/<name>.yaml file."""

    model: ModelConfig = Field(default_factory=ModelConfig)
    training: TrainConfig = Field(default_factory=TrainConfig)

    @model_validator(mode="after")
    def _history_fits_residual(self) -> PredictorConfig:
        ph = self.training.physics
        if ph.enabled and ph.residual == "incremental" and self.model.history < 2:
            raise ValueError("training.physics.residual 'incremental' needs model.history >= 2 (three states)")
        if ph.enabled and ph.residual == "rollout" and self.model.history < 1:
            raise ValueError("training.physics.residual 'rollout' needs model.history >= 1 (two states)")
        return self

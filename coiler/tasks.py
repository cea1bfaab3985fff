"""Coiling tasks: a fiber, its initial layout on the table, a target shape of the keypoints, and success rules.

A task file (``configs/tasks/<name>.yaml`` or any path) is validated strictly. Targets are *feasible*: each was made by
driving the rig along the recorded gripper path stored in the file (``coiler make-task``), so a perfect controller can reach
it. Coordinates are in the table frame (m): the clip at the origin, the fiber initially leaving it along +x.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from coiler.core.config import StrictModel, load_named, resolve_named
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig

TABLE_EXTENT_M = 5.0  # target keypoints lie within this distance of the clip along each axis (m)


class Waypoint(StrictModel):
    """A gripper (TCP) waypoint on the table: position x, y (m) and yaw about z (rad) of the fiber's end tangent."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0


class InitialLayout(StrictModel):
    """The fiber at the start of a trial: an arc of constant curvature leaving the clip along +x (gripper at its end)."""

    curvature_1_m: float = Field(default=4.0, ge=-20.0, le=20.0, description="signed curvature of the initial arc (1/m; 0 = straight)")
    curvature_jitter_1_m: float = Field(default=0.25, ge=0.0, le=5.0, description="seeded uniform perturbation of the curvature (1/m)")


class TaskConfig(StrictModel):
    """One coiling task."""

    name: str
    description: str = ""
    fiber: str = Field(description="fiber config name (configs/fibers) or path")
    dimension: int = Field(default=2, ge=2, le=3, description="2: planar task on the table")
    initial: InitialLayout = Field(default_factory=InitialLayout)
    target_m: list[list[float]] = Field(description="target keypoints (n_markers, dimension), clip first (m)")
    keypoint_weights: list[float] | None = Field(default=None, description="per-keypoint cost weights (n_markers); default all 1")
    tolerance_m: float = Field(default=0.01, gt=0.0, le=0.2, description="success: shape error <= tolerance ...")
    hold_s: float = Field(default=1.0, ge=0.0, le=10.0, description="... held for this long")
    time_limit_s: float = Field(default=30.0, gt=0.0, le=600.0, description="... before this time (s)")
    workspace_min_m: tuple[float, float] = Field(default=(-0.60, -0.05), description="gripper box, lower corner (x, y m, table frame)")
    workspace_max_m: tuple[float, float] = Field(default=(0.80, 0.80), description="gripper box, upper corner (x, y m)")
    randomize_fiber: bool = Field(default=True, description="draw friction/stiffness/damping from the fiber's ranges by seed")
    recorded_path: list[Waypoint] = Field(default_factory=list, description="gripper path that produced the target")
    made_by: str = Field(default="", description="command that produced the target")

    @field_validator("target_m")
    @classmethod
    def _target_shape(cls, rows: list[list[float]], info: ValidationInfo) -> list[list[float]]:
        dim = info.data.get("dimension", 2)
        for i, row in enumerate(rows):
            if len(row) != dim:
                raise ValueError(f"row {i} has {len(row)} coordinates, expected {dim}")
            if not all(math.isfinite(v) and abs(v) <= TABLE_EXTENT_M for v in row):
                raise ValueError(f"row {i} must be finite numbers within ±{TABLE_EXTENT_M} m of the clip")
        return rows

    @field_validator("keypoint_weights")
    @classmethod
    def _weights(cls, w: list[float] | None, info: ValidationInfo) -> list[float] | None:
        n = len(info.data.get("target_m") or [])
        if w is not None:
            if len(w) != n:
                raise ValueError(f"has {len(w)} entries, expected one per target keypoint ({n})")
            if any(v < 0 for v in w):
                raise ValueError("weights must be >= 0")
            if sum(w) <= 0:
                raise ValueError("at least one weight must be > 0")
        return w

    @model_validator(mode="after")
    def _workspace(self) -> TaskConfig:
        for axis, lo, hi in zip("xy", self.workspace_min_m, self.workspace_max_m):
            if not hi > lo:
                raise ValueError(f"workspace_max_m.{axis} ({hi}) must be > workspace_min_m.{axis} ({lo})")
        return self

    @property
    def target(self) -> np.ndarray:
        """Target keypoints, (n_markers, dimension) float64, metres, table frame."""
        return np.asarray(self.target_m, dtype=float)

    @property
    def weights(self) -> np.ndarray:
        """Per-keypoint weights (n_markers,)."""
        n = len(self.target_m)
        return np.ones(n) if self.keypoint_weights is None else np.asarray(self.keypoint_weights, dtype=float)


class Task:
    """A loaded task: its config, its fiber config and where they came from (``fiber_source``: the fiber file)."""

    def __init__(self, config: TaskConfig, fiber: FiberConfig, source: str, fiber_source: str | None = None) -> None:
        self.config = config
        self.fiber = fiber
        self.source = source
        self.fiber_source = fiber_source
        if len(config.target_m) != fiber.n_markers:
            raise ConfigError(
                f"{source}: field 'target_m': has {len(config.target_m)} keypoints, fiber '{fiber.name}' has {fiber.n_markers} markers"
            )
        if config.randomize_fiber:  # the seeded draws must be frictions a fiber can have
            fiber.friction_range(where=f"{source}: fiber '{fiber.name}' (randomize_fiber: true)")
        # An inextensible fiber: neighbouring target keypoints at most one marker spacing apart (+ the marker jitter).
        spacing = fiber.length_m / (fiber.n_markers - 1)
        gap = np.linalg.norm(np.diff(config.target, axis=0), axis=1)
        allowed = 1.02 * spacing + 2.0 * fiber.randomization.marker_jitter_m
        if gap.size and gap.max() > allowed:
            i = int(gap.argmax())
            raise ConfigError(f"{source}: field 'target_m': keypoints {i} and {i + 1} are {gap[i]:.4g} m apart, more than the "
                              f"fiber's marker spacing {spacing:.4g} m allows ({allowed:.4g} m): not a shape fiber '{fiber.name}' can take")

    @property
    def name(self) -> str:
        return self.config.name


def load_task(name_or_path: str) -> Task:
    """Load a task by name (``configs/tasks/<name>.yaml``) or path, with its fiber; one-line errors on bad input."""
    path = resolve_named("tasks", name_or_path)
    config = load_named(TaskConfig, "tasks", str(path))
    fiber_path = resolve_named("fibers", config.fiber)
    fiber = load_named(FiberConfig, "fibers", str(fiber_path))
    return Task(config, fiber, str(path), str(fiber_path))

"""Coiling tasks: a fiber, its initial layout, a target shape of the keypoints, and success rules.

A task file (``configs/tasks/<name>.yaml`` or any path) is validated strictly. Targets are *feasible*: each was made by
driving the rig along the recorded gripper path stored in the file (``coiler make-task``), so a perfect controller can reach
it. Two cells (``cell``):

- ``planar`` (``dimension: 2``): one UR5, the fiber on the table; the clip at the origin, the fiber initially leaving it
  along +x as an arc (`InitialLayout`); waypoints (x, y, yaw) of the one gripper; target (N, 2).
- ``dual`` (``dimension: 3``): two UR5s hold the fiber's ends in the air (arm 0 marker 0, arm 1 the last marker); it
  starts hanging between them (`HangingArc`: the rig's reset geometry with seeded jitter of the grip points and tool
  orientations); waypoints are both grippers' 6-DOF poses (`DualWaypoint`); target (N, 3) from arm 0's gripper to arm 1's.

Coordinates are in the table frame (m, z up, origin on the table top).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from coiler.cells import CellConfig, load_cell
from coiler.core.config import StrictModel, load, load_named, resolve_named
from coiler.core.errors import ConfigError
from coiler.core.reel import ReelConfig, check_layout_clear, check_reel_placement, check_reel_task
from coiler.core.schemas import FiberConfig, RobotConfig

TABLE_EXTENT_M = 5.0  # target keypoints lie within this distance of the clip along each axis (m)


class Waypoint(StrictModel):
    """A gripper (TCP) waypoint on the table: position x, y (m) and yaw about z (rad) of the fiber's end tangent."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0


class GripperPose(StrictModel):
    """A gripper (TCP) pose of the two-arm cell: position (m, table frame) and orientation as a rotation vector (rad, table
    frame) applied to the tool's orientation at reset (tool down, x along the span): [0, 0, 0] is the start orientation;
    a rotation about the fiber axis (x at reset) twists the fiber."""

    position_m: tuple[float, float, float]
    rotation_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("rotation_rad")
    @classmethod
    def _angle(cls, r: tuple[float, float, float]) -> tuple[float, float, float]:
        if not float(np.linalg.norm(r)) <= math.pi:
            raise ValueError(f"rotation angle {float(np.linalg.norm(r)):.3f} rad must be <= pi (a rotation vector)")
        return r


class DualWaypoint(StrictModel):
    """One waypoint of the two-arm cell: both grippers' poses, arm 0 first (they are reached together)."""

    arms: tuple[GripperPose, GripperPose]


class HangingArc(StrictModel):
    """The two-arm cell's start: both tools down at ``hold_height_m``, ``span_m`` apart along x about ``span_center_m``,
    the fiber hanging between them (the rig's reset geometry, configs/rig_dual.yaml), then per seed each grip point
    moved by up to ``position_jitter_m`` along each axis and each tool turned by up to ``orientation_jitter_rad``
    about a random axis (uniform draws) before the trial starts."""

    span_m: float = Field(default=0.40, gt=0.05, le=1.2, description="gripper-to-gripper distance along x at reset (m)")
    hold_height_m: float = Field(default=0.40, gt=0.05, le=0.9, description="height of both grip points at reset (m)")
    span_center_m: tuple[float, float] = Field(default=(0.0, 0.3), description="midpoint between the grip points (x, y m)")
    position_jitter_m: float = Field(default=0.01, ge=0.0, le=0.05, description="seeded grip-point offset per axis, at most (m)")
    orientation_jitter_rad: float = Field(default=0.05, ge=0.0, le=0.5, description="seeded tool rotation, at most (rad)")


DUAL_WORKSPACE_M = ((-0.45, -0.10, 0.03), (0.45, 0.70, 0.70))  # default gripper box of the two-arm cell (m)


def _by_fields(dual: type, planar: type):
    """A discriminator: the dual model for its instances or a mapping with one of its keys, else the planar one (so a
    bad entry's error names the fields of the model it was meant for)."""
    def tag(v) -> str:
        if isinstance(v, dual) or (isinstance(v, dict) and any(k in dual.model_fields for k in v)):
            return "dual"
        return "planar"

    return Discriminator(tag)


class InitialLayout(StrictModel):
    """The fiber at the start of a trial: an arc of constant curvature leaving the clip along +x (gripper at its end)."""

    curvature_1_m: float = Field(default=4.0, ge=-20.0, le=20.0, description="signed curvature of the initial arc (1/m; 0 = straight)")
    curvature_jitter_1_m: float = Field(default=0.25, ge=0.0, le=5.0, description="seeded uniform perturbation of the curvature (1/m)")


class TaskConfig(StrictModel):
    """One coiling task."""

    name: str
    description: str = ""
    fiber: str = Field(description="fiber config name (configs/fibers) or path")
    cell: Literal["planar", "dual"] | None = Field(default=None, description="planar: one arm, fiber on the table; dual: "
                                                       "two arms, fiber in the air (default: from dimension)")
    dimension: int = Field(default=2, ge=2, le=3, description="2: planar task on the table; 3: the two-arm cell")
    initial: Annotated[Annotated[InitialLayout, Tag("planar")] | Annotated[HangingArc, Tag("dual")],
                       _by_fields(HangingArc, InitialLayout)] = Field(default_factory=InitialLayout,
                                                description="planar: InitialLayout (arc); dual: HangingArc")
    target_m: list[list[float]] = Field(description="target keypoints (n_markers, dimension), clip (planar) or arm 0's gripper (dual) first (m)")
    keypoint_weights: list[float] | None = Field(default=None, description="per-keypoint cost weights (n_markers); default all 1")
    tolerance_m: float = Field(default=0.01, gt=0.0, le=0.2, description="success: shape error <= tolerance ...")
    hold_s: float = Field(default=1.0, ge=0.0, le=10.0, description="... held for this long")
    time_limit_s: float = Field(default=30.0, gt=0.0, le=600.0, description="... before this time (s)")
    workspace_min_m: tuple[float, ...] = Field(default=(-0.60, -0.05), description="gripper box, lower corner (planar x, y; "
                                               "dual x, y, z for both grippers; m, table frame)")
    workspace_max_m: tuple[float, ...] = Field(default=(0.80, 0.80), description="gripper box, upper corner (m)")
    randomize_fiber: bool = Field(default=True, description="draw friction/stiffness/damping from the fiber's ranges by seed")
    recorded_path: list[Annotated[Annotated[Waypoint, Tag("planar")] | Annotated[DualWaypoint, Tag("dual")],
                                  _by_fields(DualWaypoint, Waypoint)]] = Field(default_factory=list, description="gripper path that produced "
                                                                "the target (planar: Waypoint; dual: DualWaypoint)")
    made_by: str = Field(default="", description="command that produced the target")
    reel: ReelConfig | None = Field(default=None, description="a reel on the table the fiber is wound around (planar cell; "
                                    "coiler.core.reel); the task then succeeds by the reel rule (coiler.reel_metrics)")
    wrap_target_rad: float | None = Field(default=None, gt=0.0, le=8.0 * math.pi,
                                          description="with a reel: the wrap angle to reach (rad), (0, 8 pi]")

    @field_validator("dimension")
    @classmethod
    def _cell_dimension(cls, dim: int, info: ValidationInfo) -> int:
        cell = info.data.get("cell")
        if cell is not None and load_cell(cell).dimension != dim:
            raise ValueError(f"cell '{cell}' takes dimension {load_cell(cell).dimension} keypoints, got {dim} "
                             f"(a {'planar' if dim == 2 else '3D'} task cannot run on the {cell} cell)")
        return dim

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

    @model_validator(mode="before")
    @classmethod
    def _cell_defaults(cls, data):
        """The dual cell's defaults where the planar ones would not fit: its start layout and its 3D gripper box."""
        if isinstance(data, dict) and (data.get("cell") == "dual" or (data.get("cell") is None and data.get("dimension") == 3)):
            data = dict(data)
            data.setdefault("dimension", 3)
            if not data.get("initial"):
                data["initial"] = HangingArc()
            data.setdefault("workspace_min_m", DUAL_WORKSPACE_M[0])
            data.setdefault("workspace_max_m", DUAL_WORKSPACE_M[1])
        return data

    @model_validator(mode="after")
    def _cell(self) -> TaskConfig:
        cell = self.cell or ("dual" if self.dimension == 3 else "planar")
        want = HangingArc if cell == "dual" else InitialLayout
        if not isinstance(self.initial, want):
            raise ValueError(f"field 'initial': the {cell} cell starts from a {want.__name__} "
                             f"({', '.join(want.model_fields)}), got {type(self.initial).__name__} fields")
        step = DualWaypoint if cell == "dual" else Waypoint
        if any(not isinstance(w, step) for w in self.recorded_path):
            raise ValueError(f"field 'recorded_path': the {cell} cell's waypoints are {step.__name__}s")
        object.__setattr__(self, "cell", cell)  # resolved once (the model is frozen)
        if self.reel is not None and load_cell(cell).setup != "table_one_arm":
            raise ValueError(f"field 'reel': reels stand on the planar cell's table; the {cell} cell has none (a reel task "
                             "runs on the planar cell)")
        if (self.reel is None) != (self.wrap_target_rad is None):
            raise ValueError("fields 'reel' and 'wrap_target_rad' go together: a reel task gives both, others neither")
        return self

    @model_validator(mode="after")
    def _workspace(self) -> TaskConfig:
        for name in ("workspace_min_m", "workspace_max_m"):
            if len(getattr(self, name)) != self.dimension:
                raise ValueError(f"field '{name}': expected {self.dimension} values (one per axis), got {len(getattr(self, name))}")
        for axis, lo, hi in zip("xyz", self.workspace_min_m, self.workspace_max_m):
            if not hi > lo:
                raise ValueError(f"workspace_max_m.{axis} ({hi}) must be > workspace_min_m.{axis} ({lo})")
        return self

    @property
    def n_u(self) -> int:
        """Control inputs of the task's cell (its file, configs/cells/): planar 3 (vx, vy, wz), dual 12 (two 6-D
        twists, arm 0 first)."""
        return load_cell(self.cell).n_u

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
        if config.reel is not None:  # the planar cell: clip at the table origin, the fiber leaving along +x
            robot = load(RobotConfig, load_cell(config.cell).path("robots"))
            check_reel_placement(config.reel, (0.0, 0.0), 0.0, robot.base_position_m, 0.5 * fiber.diameter_m,
                                 0.5 * fiber.marker_diameter_m, source)
            check_reel_task(config.reel, config.wrap_target_rad, fiber.length_m, fiber.diameter_m, fiber.min_bend_radius, source)
            k, dk = config.initial.curvature_1_m, config.initial.curvature_jitter_1_m
            check_layout_clear(config.reel, fiber.length_m, (k - dk, k, k + dk), 0.5 * fiber.diameter_m, source)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def cell(self) -> str:
        """The cell the task runs on: "planar" or "dual"."""
        return self.config.cell

    @property
    def cell_config(self) -> CellConfig:
        """The task's cell, as its file says (configs/cells/<cell>.yaml)."""
        return load_cell(self.config.cell)

    def require_cell(self, cell: str | None, flag: str = "--cell") -> None:
        """A task of another cell than ``cell`` (None: any) is a one-line `ConfigError` naming the task file."""
        if cell is not None and cell != self.cell:
            raise ConfigError(f"{self.source}: task '{self.name}' is for the {self.cell} cell (dimension {self.config.dimension}), "
                              f"not the {cell} cell ({flag} {cell})")

    @property
    def n_u(self) -> int:
        """Control inputs of the task's cell (planar 3, dual 12)."""
        return self.config.n_u


def load_task(name_or_path: str) -> Task:
    """Load a task by name (``configs/tasks/<name>.yaml``) or path, with its fiber; one-line errors on bad input."""
    path = resolve_named("tasks", name_or_path)
    config = load_named(TaskConfig, "tasks", str(path))
    fiber_path = resolve_named("fibers", config.fiber)
    fiber = load_named(FiberConfig, "fibers", str(fiber_path))
    return Task(config, fiber, str(path), str(fiber_path))

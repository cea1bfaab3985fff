"""Configuration of the two-arm cell (configs/rig_dual.yaml, configs/robot_dual.yaml).

Frames as in the planar cell: the table frame has z up and its origin on the table top. Two UR5s stand on the table
facing each other along x; arm 0 holds the fiber's start (arc length 0, marker 0), arm 1 its end (marker 12). At
reset both tools point down at ``hold_height_m`` above the table, ``span_m`` apart along x about ``span_center_m``,
and the fiber hangs between them as the catenary of its length through the two grip points; it then settles under
gravity (and may touch the table).

Contact. Self-contact of the fiber is on (``fiber_model.self_collision``, every segment a capsule). Bullet's default
solver left a loop pulled tight 0.64 diameters deep in itself (10 iterations, contact ERP 0.2, 120 Hz); 30 iterations
with contact ERP 0.8 left 0.06 diameters (tests/test_fiber_self_contact.py measures it), hence the defaults below.

Named after its cell: the two-arm cell's layout and contact settings (its cell file, configs/cells/dual.yaml, points
here).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, UnitFloat, config_root, load
from coiler.core.constants import G_M_S2
from coiler.core.schemas import RobotConfig
from sim_rig.fiber import FiberModelConfig

Rgba = tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat]


def _dual_fiber_model() -> FiberModelConfig:
    return FiberModelConfig(self_collision=True, contact_every=1)


class DualRigConfig(StrictModel):
    """The two-arm cell besides the fiber, the robots and the camera."""

    fiber_model: FiberModelConfig = Field(default_factory=_dual_fiber_model, description="fiber discretisation (self-contact on)")
    solver_iterations: int = Field(default=30, ge=1, le=500, description="Bullet solver iterations per step (self-contact needs ~30)")
    contact_erp: float = Field(default=0.8, gt=0.0, le=1.0, description="Bullet contact error reduction (0.2 let a tight loop sink 0.64 d into itself)")
    gravity_m_s2: float = Field(default=G_M_S2, ge=0.0, le=20.0, description="gravitational acceleration (m/s², along −z)")
    table_size_m: tuple[float, float] = Field(default=(2.4, 1.6), description="table top extent in x and y (m); camera background only")
    table_center_m: tuple[float, float] = Field(default=(0.0, 0.3), description="table top centre (m)")
    table_friction: float = Field(default=1.0, gt=0.0, le=2.0, description="Bullet friction of the table (the fiber's is matched)")
    table_rgba: Rgba = Field(default=(0.30, 0.32, 0.36, 1.0), description="table colour (RGBA 0..1), the image background")
    span_center_m: tuple[float, float] = Field(default=(0.0, 0.3), description="midpoint between the grip points at reset (m)")
    span_m: float = Field(default=0.40, gt=0.0, le=1.2, description="gripper-to-gripper distance along x at reset (m), < fiber length")
    hold_height_m: float = Field(default=0.40, gt=0.0, le=0.9, description="height of both grip points above the table at reset (m)")
    settle_s: float = Field(default=1.0, ge=0.0, le=10.0, description="physics time the hanging fiber settles at reset before t = 0 (s)")
    randomize: bool = Field(default=False, description="draw fiber parameters from the fiber's ranges by seed at every reset")
    command_timeout_s: float = Field(default=0.05, gt=0.0, le=1.0, description="extrapolate the last command this long, then hold (s)")
    ik_iterations: int = Field(default=200, ge=100, le=5000, description="IK iterations at reset")
    ik_tolerance_m: float = Field(default=1.0e-5, gt=0.0, le=1.0e-2, description="max TCP error accepted at reset (m)")
    slip_error_m: float = Field(
        default=0.002, gt=0.0, le=0.05,
        description="a grip point farther than this from its fiber end has slipped (m): the clamp is force-limited, so a "
        "fiber pulled beyond its length trails the gripper; holding it measured < 0.1 mm",
    )

    @model_validator(mode="after")
    def _check(self) -> DualRigConfig:
        if not 0.0 < min(self.table_size_m) <= max(self.table_size_m) <= 20.0:
            raise ValueError("table_size_m must be in (0, 20] m in x and y")
        if not self.fiber_model.self_collision:
            raise ValueError("fiber_model.self_collision must be true in the two-arm cell (the fiber coils onto itself)")
        return self

    @property
    def physics_hz(self) -> float:
        return self.fiber_model.physics_hz


class DualRobotConfig(StrictModel):
    """The cell's arms, arm 0 (holds the fiber's start) first; each a full `RobotConfig` (base pose, TCP, limits)."""

    arms: list[RobotConfig] = Field(description="exactly two UR5s: [start-end arm, end arm]")

    @model_validator(mode="after")
    def _check(self) -> DualRobotConfig:
        if len(self.arms) != 2:
            raise ValueError(f"arms: expected 2 arms, got {len(self.arms)}")
        return self


def load_dual_rig_config(path: Path | str | None = None) -> DualRigConfig:
    """configs/rig_dual.yaml (or ``path``); bad values raise a one-line `ConfigError`."""
    return load(DualRigConfig, config_root() / "rig_dual.yaml" if path is None else path)


def load_dual_robot_config(path: Path | str | None = None) -> DualRobotConfig:
    """configs/robot_dual.yaml (or ``path``)."""
    return load(DualRobotConfig, config_root() / "robot_dual.yaml" if path is None else path)

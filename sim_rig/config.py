"""Configuration of the simulated rig (configs/rig.yaml): world, table, clip, initial fiber layout, tracking.

Frames: the table frame has its origin on the table top at the clip, z up. The fiber's fixed end is held by the
clip at ``clip_position_m`` with the fiber leaving it along heading ``clip_yaw_rad``; with the shipped values the
clip is the table origin, the fiber leaves along +x, and its working half-plane is y >= 0 (the UR5 stands behind
it at y = -0.20 m, configs/robot.yaml).

The physics rate is the fiber model's (``fiber_model.physics_hz``): the rate its validation was run at, so there
is one number, not two that can disagree.
"""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, UnitFloat, config_root, load
from coiler.core.constants import G_M_S2
from coiler.core.reel import ReelConfig
from sim_rig.fiber import FiberModelConfig

Rgba = tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat]  # colour channels in [0, 1]


class LayoutConfig(StrictModel):
    """Initial fiber shape on the table: a curve of constant signed curvature leaving the clip.

    curvature 0 = straight; > 0 turns left (counter-clockwise seen from above). The default (4 m⁻¹, radius 0.25 m)
    lays the 0.6 m fiber as a 138° arc and the 1.0 m fiber as a 229° arc, both with the free end inside the UR5's
    well-conditioned workspace. A task may give an explicit polyline instead (`SimRig.reset(seed, layout_m=...)`).
    """

    curvature_1_m: float = Field(default=4.0, ge=-20.0, le=20.0, description="signed curvature of the initial arc (1/m)")


class RigConfig(StrictModel):
    """The simulated cell: everything the rig needs besides the fiber, the robot and the camera."""

    fiber_model: FiberModelConfig = Field(default_factory=FiberModelConfig, description="fiber discretisation and physics rate")
    solver_iterations: int = Field(default=10, ge=1, le=500, description="Bullet constraint-solver iterations per step")
    gravity_m_s2: float = Field(default=G_M_S2, ge=0.0, le=20.0, description="gravitational acceleration (m/s², along −z)")
    table_size_m: tuple[float, float] = Field(default=(2.4, 1.6), description="table top extent in x and y (m); camera background only")
    table_center_m: tuple[float, float] = Field(default=(0.0, 0.3), description="table top centre in the table frame (m)")
    table_friction: float = Field(
        default=1.0, gt=0.0, le=2.0,
        description="Bullet friction of the table; the fiber's is set so the product equals the fiber's μ",
    )
    table_rgba: Rgba = Field(default=(0.30, 0.32, 0.36, 1.0), description="table colour (RGBA 0..1), used as the image background")
    clip_position_m: tuple[float, float] = Field(default=(0.0, 0.0), description="fixed fiber end on the table (m, table frame)")
    clip_yaw_rad: float = Field(default=0.0, ge=-math.pi, le=math.pi, description="heading of the fiber leaving the clip (rad)")
    initial_layout: LayoutConfig = Field(default_factory=LayoutConfig, description="default initial fiber shape")
    settle_s: float = Field(default=0.5, ge=0.0, le=10.0, description="physics time the fiber settles at reset before t = 0 (s)")
    randomize: bool = Field(default=False, description="draw fiber parameters from the fiber's ranges by seed at every reset")
    command_timeout_s: float = Field(
        default=0.05, gt=0.0, le=1.0,
        description="the arm extrapolates the last joint command with its velocity for at most this long, then holds",
    )
    ik_iterations: int = Field(default=200, ge=100, le=5000, description="IK iterations at reset (measured: 20 left 20–77 mm from a far start, 100+ converge)")
    ik_tolerance_m: float = Field(default=1.0e-5, gt=0.0, le=1.0e-2, description="max TCP error accepted at reset (m)")
    gripper_yaw_offset_rad: float = Field(
        default=0.0, ge=-math.pi, le=math.pi, description="tool x heading relative to the fiber's end tangent at reset (rad)"
    )
    reel: ReelConfig | None = Field(default=None, description="a reel on the table (sim_rig.reel; None: no reel)")

    @model_validator(mode="after")
    def _check(self) -> RigConfig:
        if not 0.0 < min(self.table_size_m) <= max(self.table_size_m) <= 20.0:
            raise ValueError("table_size_m must be in (0, 20] m in x and y")
        if self.reel is not None and not self.fiber_model.self_collision:
            raise ValueError("reel: the fiber needs self-contact (fiber_model.self_collision) so that a second turn lies "
                             "beside the first (sim_rig.reel.with_reel sets it)")
        return self

    @property
    def physics_hz(self) -> float:
        """The fixed physics rate (Hz): the fiber model's validated rate."""
        return self.fiber_model.physics_hz


def default_rig_path() -> Path:
    """configs/rig.yaml."""
    return config_root() / "rig.yaml"


def load_rig_config(path: Path | str | None = None) -> RigConfig:
    """Load a rig config (default configs/rig.yaml); bad values raise a one-line `ConfigError`."""
    return load(RigConfig, default_rig_path() if path is None else path)

"""A cell is a configuration: ``configs/cells/<name>.yaml`` says what a cell is made of (validated `CellConfig`).

The arms (each with the twist components it is driven in and the marker its gripper holds; their mounts are in the
robot file the cell names), the dimension of the keypoints, its physical trial set-up, the cameras, the files of its rig, perception and MPC
settings, the safety rules it asks, and the model manifest's name of its layout. A task names its cell (`coiler.tasks`);
the loop, the trial and the commands read what differs from here instead of branching on the cell's name. The cell
file points at the existing config files rather than repeating them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load_named
from coiler.core.types import PLANAR_TWIST, SPATIAL_TWIST

#: the twist components a cell of each dimension may drive (table frame)
TWIST_OF_DIMENSION = {2: PLANAR_TWIST, 3: SPATIAL_TWIST}
SafetyRuleName = Literal["tcp_height", "table_clearance", "overstretch_from_clip", "overstretch_between_grippers", "gripper_slip"]


class ArmConfig(StrictModel):
    """One arm of a cell: what it is driven in and what it holds (its mount, TCP and limits: the cell's robot file)."""

    twist: tuple[str, ...] = Field(min_length=1, description="the TCP twist components (table frame) of this arm's control, in order")
    holds_marker: int = Field(description="the marker its gripper holds: 0 the fiber's start, -1 its end")


class CellSafety(StrictModel):
    """The cell's safety rules (`coiler.safety`, asked in this order before the rules every cell shares); their
    thresholds are the loop's (configs/loop.yaml)."""

    rules: tuple[SafetyRuleName, ...] = Field(min_length=1)


class CellConfig(StrictModel):
    """One cell: arms, dimension, cameras, control layout, driven markers, safety rules and the files that detail them
    (paths relative to configs/)."""

    name: str
    description: str = ""
    dimension: Literal[2, 3] = Field(description="the keypoints' dimension: 2 on the table plane, 3 in space")
    setup: Literal["table_one_arm", "hanging_two_arms"] = Field(
        description="the physical trial set-up: the rig, its seeded start, the sensor, motion and target (coiler.trial.CELL_SETUPS)")
    rig: str = Field(description="the rig's config file")
    robots: str = Field(description="the arms' config file: mounts (base position, yaw), TCP, limits, servo rate")
    arms: list[ArmConfig] = Field(min_length=1, description="the arms, arm 0 first (the control's order)")
    cameras: str = Field(description="the cameras' config file (one camera or a camera set)")
    perception: str = Field(description="the keypoint sensor's config file")
    mpc: str = Field(description="the MPC's config file")
    model_cell: str = Field(description="the model manifest's name of this layout (`coiler.predictor.manifest.cell_name`)")
    safety: CellSafety
    rerun: bool = Field(default=False, description="coiler run --rerun can record run.rrd on this cell")

    @model_validator(mode="after")
    def _arms(self) -> CellConfig:
        allowed = TWIST_OF_DIMENSION[self.dimension]
        for i, arm in enumerate(self.arms):
            bad = [c for c in arm.twist if c not in allowed]
            if bad or len(set(arm.twist)) != len(arm.twist):
                raise ValueError(f"field 'arms.{i}.twist': expected distinct components of {', '.join(allowed)} "
                                 f"(a dimension-{self.dimension} cell), got {', '.join(arm.twist)}")
        held = [a.holds_marker for a in self.arms]
        if len(set(held)) != len(held):
            raise ValueError(f"field 'arms': two arms hold the same marker ({held})")
        return self

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def n_u(self) -> int:
        """The control's length: every arm's twist components."""
        return sum(len(a.twist) for a in self.arms)

    @property
    def twist_layout(self) -> tuple[str, ...]:
        """The control's components in order: the one arm's twist names, or each arm's prefixed ``arm<i>_``."""
        if self.n_arms == 1:
            return tuple(self.arms[0].twist)
        return tuple(f"arm{i}_{c}" for i, a in enumerate(self.arms) for c in a.twist)

    def path(self, field: str) -> Path:
        """The file a field names (``rig``, ``robots``, ``cameras``, ``perception``, ``mpc``), under configs/."""
        return config_root() / getattr(self, field)


def cell_names() -> list[str]:
    """The shipped cells (configs/cells/*.yaml)."""
    return sorted(p.stem for p in (config_root() / "cells").glob("*.yaml"))


def load_cell(name_or_path: str) -> CellConfig:
    """A cell by name (configs/cells/<name>.yaml) or path; one-line errors on bad input."""
    return load_named(CellConfig, "cells", name_or_path)

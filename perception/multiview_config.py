"""Settings of the two-camera (3D) cell's perception (configs/perception_dual.yaml): the multi-view marker sensor and
the calibration of its cameras (the cameras themselves: configs/cameras_dual.yaml, `sim_rig.camera.CameraSetConfig`).

All lengths in metres, image quantities in pixels. The planar cell's `PerceptionConfig` is untouched; the bead
detection settings and the ChArUco calibration flow are the same models (`DetectionConfig`, `CalibrationConfig`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load
from perception.config import CalibrationConfig, DetectionConfig, PosedBoardPlacement


class MultiViewCalibrationConfig(CalibrationConfig):
    """Calibration of every camera of the cell from one image per board placement: each camera's intrinsics by Zhang's
    method (the placements are tilted differently), then its pose by one PnP over all placements (as the planar cell).
    Every camera must see the board at every placement."""

    placements: list[PosedBoardPlacement] = Field(min_length=3, description="board poses (tilted, on a stand), one image each")
    intrinsics: Literal["estimate", "config"] = Field(
        default="estimate", description="estimate: fx, fy, cx, cy from the board images; config: taken from the camera config"
    )
    max_focal_error_fraction: float = Field(
        default=0.05, gt=0.0, lt=1.0,
        description="estimated focal lengths farther than this fraction from the camera config's nominal ones fail the calibration",
    )


class TriangulationConfig(StrictModel):
    """Two-view triangulation of each marker: DLT start, Gauss–Newton refinement of the reprojection error."""

    refine_iterations: int = Field(default=3, ge=0, le=20, description="Gauss–Newton steps on the summed squared reprojection error")
    max_reprojection_error_px: float = Field(
        default=2.0, gt=0.0,
        description="a marker whose refined point reprojects farther than this from a view's detection is not a two-view "
        "match: the view nearer the track's prediction is kept, the other dropped",
    )
    min_ray_angle_deg: float = Field(
        default=3.0, gt=0.0, lt=90.0, description="two rays closer to parallel than this give no depth: treated as one view"
    )


class MultiViewTrackingConfig(StrictModel):
    """Ordering (gripper 0 → gripper 1), identity and fill-in of the markers in 3D."""

    n_markers: int = Field(default=13, ge=2, le=64, description="markers on the fiber, marker 0 at gripper 0, the last at gripper 1")
    gate_m: float = Field(default=0.012, gt=0.0, description="base gate around a marker's predicted position (m), converted to px per view")
    gate_speed_gain: float = Field(default=0.5, ge=0.0, description="the gate widens by this times the marker's last per-frame displacement")
    gate_growth_m: float = Field(default=0.002, ge=0.0, description="per frame a marker is hidden, its gate widens by this (m)")
    gate_max_m: float = Field(default=0.04, gt=0.0, description="upper bound of the widened gate (m)")
    spacing_slack: float = Field(default=0.15, ge=0.0, le=1.0, description="a chord between neighbours may exceed the arc spacing by this fraction")
    velocity_gain: float = Field(default=0.8, ge=0.0, le=1.0, description="constant-velocity prediction weight (0 = previous position)")
    hidden_velocity_decay: float = Field(default=0.7, ge=0.0, le=1.0, description="per-frame decay of a hidden marker's extrapolated velocity")
    single_view_confidence: float = Field(
        default=0.3, gt=0.0, lt=1.0,
        description="confidence of a marker seen in one view only (its depth along that ray comes from the track)",
    )
    anchor_tolerance_m: float = Field(default=0.03, gt=0.0, description="an end marker must be seen within this of its gripper's TCP (m)")
    max_gap: int = Field(default=4, ge=1, description="more consecutive markers hidden in both views than this → lost")
    min_visible: int = Field(default=6, ge=2, description="fewer markers seen (in at least one view) than this → lost")
    reorder_margin: int = Field(
        default=2, ge=1,
        description="if ordering afresh from gripper 0 triangulates this many more markers than the track, the track is "
        "replaced: recovery from a wrong depth or a shifted identity",
    )
    end_markers: Literal["measured", "gripper"] = Field(
        default="measured",
        description="measured: the end markers where the views put them (hidden: at the gripper); gripper: always at the "
        "grippers' kinematic TCPs (confidence 1) — an end bead half inside its gripper gives a biased centroid",
    )
    ordering: Literal["global", "grown"] = Field(
        default="global",
        description="start-up / re-ordering: global — one chain from gripper 0 to gripper 1 by dynamic programming over "
        "all two-view points (tracking3d.order_globally); grown — grown greedily from each gripper, both must agree",
    )
    max_lost_frames: int = Field(default=10, ge=1, description="after this many lost frames in a row the track is dropped and re-initialised")


class MultiViewConfig(StrictModel):
    """Everything `MultiViewMarkerSensor` needs besides the cameras' calibrations and the fiber."""

    detection: DetectionConfig
    calibration: MultiViewCalibrationConfig
    triangulation: TriangulationConfig = Field(default_factory=TriangulationConfig)
    tracking: MultiViewTrackingConfig = Field(default_factory=MultiViewTrackingConfig)
    work_centre_m: tuple[float, float, float] = Field(
        default=(0.0, 0.3, 0.3), description="a point in the middle of the work volume (table frame, m): sets each view's expected bead area"
    )

    @model_validator(mode="after")
    def _gates(self) -> MultiViewConfig:
        if self.tracking.gate_max_m < self.tracking.gate_m:
            raise ValueError("tracking.gate_max_m must be >= tracking.gate_m")
        return self


def load_multiview_config(path: Path | str | None = None) -> MultiViewConfig:
    """configs/perception_dual.yaml (or `path`); one-line `ConfigError` on any problem."""
    return load(MultiViewConfig, config_root() / "perception_dual.yaml" if path is None else path)

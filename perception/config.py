"""Perception settings (configs/perception.yaml): marker colour, back-projection, tracking, calibration board.

All lengths in metres, image quantities in pixels, hues on OpenCV's 0–179 scale.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load


class ColourRange(StrictModel):
    """One HSV box a marker pixel may fall in (OpenCV scales: H 0–179, S and V 0–255). A red marker needs two (hue wraps)."""

    hue_min: int = Field(ge=0, le=179, description="lowest hue (inclusive)")
    hue_max: int = Field(ge=0, le=179, description="highest hue (inclusive)")
    sat_min: int = Field(default=120, ge=0, le=255, description="lowest saturation: markers are saturated, table/arm are not")
    val_min: int = Field(default=60, ge=0, le=255, description="lowest value (brightness)")

    @model_validator(mode="after")
    def _check(self) -> ColourRange:
        if self.hue_max < self.hue_min:
            raise ValueError("hue_max must be >= hue_min (split a wrapping range in two)")
        return self


class DetectionConfig(StrictModel):
    """Colour segmentation of the marker beads and back-projection of their centroids."""

    colour_ranges: list[ColourRange] = Field(min_length=1, description="HSV boxes of the marker colour (union)")
    min_area_px: int = Field(default=3, ge=1, description="smallest blob kept (px); smaller ones are noise")
    max_area_px: int = Field(default=600, ge=1, description="largest blob kept (px); larger ones are not a bead")
    partial_area_fraction: float = Field(
        default=0.5, gt=0.0, le=1.0,
        description="a blob smaller than this fraction of the expected bead area is a partly hidden bead: kept, low confidence",
    )
    occluder_margin_m: float = Field(
        default=0.01, gt=0.0, description="depth image: a pixel next to a bead this much nearer the camera is an occluder (m)"
    )
    occluded_weight: float = Field(default=0.5, gt=0.0, le=1.0, description="weight (confidence) of a bead with an occluder next to it")
    merge_area_fraction: float = Field(
        default=1.6, gt=1.0, description="a blob larger than this multiple of the expected bead area holds two touching beads"
    )
    pixel_offset_px: tuple[float, float] = Field(
        default=(0.0, 0.0),
        description="added to measured pixel coordinates before the intrinsics: (0, 0) for a real camera and for sim_rig's camera "
        "(which corrects TinyRenderer in its projection matrix); (0, 1) for raw TinyRenderer with the textbook matrix",
    )
    marker_centre_height_m: float = Field(
        default=0.0005, ge=0.0, le=0.1, description="height of the bead centres above the table: the back-projection plane (m)"
    )
    lift_threshold_m: float = Field(
        default=0.005, gt=0.0,
        description="2D output: a bead whose depth puts it more than this above the plane is placed by its depth, not the plane (m)",
    )
    lost_above_m: float = Field(
        default=0.05, gt=0.0, description="2D output: a marker this far above the table (by depth) makes the frame 'lost' (m)"
    )
    marker_diameter_m: float = Field(default=0.008, gt=0.0, le=0.05, description="bead diameter (m): expected blob area, depth offset")


class TrackingConfig(StrictModel):
    """Ordering, identity and fill-in of the keypoints across frames."""

    n_markers: int = Field(default=13, ge=2, le=64, description="markers on the fiber, marker 0 at the clip")
    gate_m: float = Field(default=0.010, gt=0.0, description="base gate: a detection farther than this from a marker's prediction is not that marker (m)")
    gate_speed_gain: float = Field(default=0.5, ge=0.0, description="the gate widens by this times the marker's last per-frame displacement")
    gate_max_m: float = Field(default=0.03, gt=0.0, description="upper bound of the widened gate (m)")
    gate_growth_m: float = Field(
        default=0.002, ge=0.0,
        description="per hidden frame, the gate of a marker in a hidden end stretch (no seen neighbour beyond it) widens by this (m)",
    )
    inner_gate_growth_m: float = Field(
        default=0.001, ge=0.0,
        description="per hidden frame, the gate of a hidden marker between known ones widens by this (m): its fill-in ages, "
        "and a marker that reappears away from it must still be taken back",
    )
    inner_gate_delay_frames: int = Field(
        default=5, ge=0, description="... starting this many frames after it was hidden (a fresh fill-in is good: no widening)"
    )
    interior_fill: str = Field(
        default="auto", pattern="^(memory|hermite|auto)$",
        description="fill-in of a hidden stretch between known markers: its remembered shape moved rigidly ('memory'), the "
        "cubic Hermite curve through the known neighbours ('hermite'), or memory weighted by how rigidly the sides moved ('auto')",
    )
    fill_bend_scale_rad: float = Field(default=0.1, gt=0.0, description="auto fill: scale θ₀ of the relative turn of the gap's two sides (rad)")
    fill_chord_scale: float = Field(default=0.05, gt=0.0, description="auto fill: change of the gap's chord, in arc spacings (c₀)")
    end_fill: str = Field(
        default="rigid", pattern="^(rigid|velocity)$",
        description="fill-in of a hidden end stretch: 'rigid' (previous shape moved with the last two seen markers) or 'velocity'",
    )
    spacing_slack: float = Field(
        default=0.15, ge=0.0, le=1.0,
        description="a chord between neighbours may exceed the arc spacing by this fraction (bead noise, marker jitter)",
    )
    velocity_gain: float = Field(default=0.8, ge=0.0, le=1.0, description="constant-velocity prediction weight (0 = previous position)")
    hidden_velocity_decay: float = Field(
        default=0.7, ge=0.0, le=1.0, description="per-frame decay of a hidden marker's extrapolated velocity"
    )
    reorder_margin: int = Field(
        default=2, ge=1,
        description="if ordering afresh from the clip sees this many more markers than the track (with as many full beads "
        "unexplained), the track is replaced: recovery from a shifted identity",
    )
    trust_clip: bool = Field(
        default=True, description="report marker 0 at the clip position (it is clamped there); its detection only confirms it"
    )
    clip_tolerance_m: float = Field(default=0.02, gt=0.0, description="marker 0 must be seen within this distance of the clip (m)")
    max_gap: int = Field(default=4, ge=1, description="more consecutive hidden markers than this → lost")
    min_visible: int = Field(default=6, ge=2, description="fewer markers seen than this → lost")
    max_hidden_frames: int = Field(default=30, ge=1, description="an unanchored end stretch extrapolated for more frames than this → lost ...")
    max_unanchored_tail: int = Field(
        default=1, ge=0, description="... if it holds more markers than this (the last marker alone under the gripper is only degraded)"
    )


class BoardConfig(StrictModel):
    """A ChArUco calibration board (geometry only; where it lies is a `BoardPlacement`).

    Board frame (OpenCV's): origin at the top-left outer corner of the chessboard, x along the squares_x side,
    y along the squares_y side, z into the board (down into the table when it lies face up).
    """

    squares_x: int = Field(default=7, ge=3, description="squares along the board x side")
    squares_y: int = Field(default=5, ge=3, description="squares along the board y side")
    square_length_m: float = Field(default=0.06, gt=0.0, description="chess square side (m)")
    marker_length_m: float = Field(default=0.045, gt=0.0, description="ArUco marker side (m), < square_length_m")
    dictionary: str = Field(default="DICT_4X4_50", description="cv2.aruco predefined dictionary name")
    texture_px_per_square: int = Field(default=96, ge=16, le=512, description="texture resolution used by the sim board (px per square)")

    @model_validator(mode="after")
    def _check(self) -> BoardConfig:
        if self.marker_length_m >= self.square_length_m:
            raise ValueError("marker_length_m must be < square_length_m")
        return self


class BoardPlacement(StrictModel):
    """Where the board lies face up on the table (a locating-pin position on a real cell).

    board x → table Rz(yaw)·x, board y → table Rz(yaw)·(−y), board z → table −z; origin_m is the board origin.
    """

    origin_m: tuple[float, float, float] = Field(description="board origin (top-left chessboard corner) in the table frame (m); z = printed surface")
    yaw_rad: float = Field(default=0.0, description="rotation of the board about table z (rad)")


class PosedBoardPlacement(BoardPlacement):
    """A board held on a stand, tilted and above the table (the two-arm cell's calibration: tilted views fix the
    intrinsics too). Board → table rotation Rz(yaw)·Ry(pitch)·Rx(roll)·diag(1, −1, −1) about origin_m (zero tilt: a
    `BoardPlacement`)."""

    roll_rad: float = Field(default=0.0, ge=-1.3, le=1.3, description="tilt about table x, applied before pitch and yaw (rad)")
    pitch_rad: float = Field(default=0.0, ge=-1.3, le=1.3, description="tilt about table y, applied before yaw (rad)")


class CalibrationConfig(StrictModel):
    """The board, where it is placed for the calibration images, and the acceptance rules.

    Several placements spread over the image are solved as one PnP problem: with one board in the middle of a
    narrow-angle overhead view, tilt and sideways shift are nearly interchangeable (measured in TinyRenderer,
    one 7×5 board: 5 mm / 0.26° pose error); four placements near the image corners gave 0.4 mm / 0.02°.
    """

    board: BoardConfig = Field(default_factory=BoardConfig)
    placements: list[BoardPlacement] = Field(min_length=1, description="board placements, one image each")
    min_corners: int = Field(default=12, ge=4, description="fewer ChArUco corners found in all images than this → calibration fails")
    max_reprojection_error_px: float = Field(default=0.5, gt=0.0, description="RMS reprojection error above this → calibration fails")


class PerceptionConfig(StrictModel):
    """Everything `MarkerSensor` and `coiler calibrate` need besides the camera intrinsics and the calibration file."""

    detection: DetectionConfig
    tracking: TrackingConfig = Field(default_factory=TrackingConfig)
    calibration: CalibrationConfig
    output_dims: int = Field(default=2, ge=2, le=3, description="2: (x, y) on the table plane; 3: (x, y, z) with z from depth")


def default_path() -> Path:
    """configs/perception.yaml."""
    return config_root() / "perception.yaml"


def load_perception_config(path: Path | str | None = None) -> PerceptionConfig:
    """Load configs/perception.yaml (or `path`); one-line `ConfigError` on any problem."""
    return load(PerceptionConfig, default_path() if path is None else path)

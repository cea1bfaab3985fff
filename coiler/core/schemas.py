"""Config models shared by several components: the fiber and the camera.

Rig-only settings live in `sim_rig.config`; task settings in `coiler.tasks`. All SI units.
"""

from __future__ import annotations

import math
import re

from pydantic import Field, model_validator

from coiler.core.config import StrictModel
from coiler.core.errors import ConfigError


class Range(StrictModel):
    """A closed interval [low, high] a randomised parameter is drawn from (uniformly)."""

    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.high < self.low:
            raise ValueError(f"high ({self.high}) must be >= low ({self.low})")
        return self


# The default scales, each centred on 1: (low + high) / 2 = 1. Around the shipped fibers' nominal values they give
# the intervals the shipped models were trained on (0.35 × 4/7 … 10/7 = 0.2 … 0.5; 2.5625 GPa × 32/41 … 50/41 =
# 2.0 … 3.125 GPa; 1.05 × 2/3 … 4/3 = 0.7 … 1.4).
DEFAULT_FRICTION_SCALE = Range(low=4.0 / 7.0, high=10.0 / 7.0)
DEFAULT_STIFFNESS_SCALE = Range(low=32.0 / 41.0, high=50.0 / 41.0)
DEFAULT_DAMPING_SCALE = Range(low=2.0 / 3.0, high=4.0 / 3.0)


class FiberRandomization(StrictModel):
    """Ranges for per-seed randomisation (training data, seeded trials, 'untrained fiber' tests). Every range is a scale
    of the fiber's own nominal value, and every default range is centred on 1, so a fiber file's ``friction`` (or E,
    damping ratio) is the centre (the mean) of its trials.

    The defaults give the shipped fibers (μ 0.35, E 2.5625 GPa, damping ratio 1.05) the intervals their models were
    trained on: μ 0.2 … 0.5, E 2.0 … 3.125 GPa, damping ratio 0.7 … 1.4 (`DEFAULT_FRICTION_SCALE` & co.).
    """

    friction_scale: Range = Field(default=DEFAULT_FRICTION_SCALE,
                                  description="multiplies the fiber's friction μ (μ × high must stay ≤ 2), within [0, 10]")
    stiffness_scale: Range = Field(default=DEFAULT_STIFFNESS_SCALE, description="multiplies E (bending & twist stiffness), within [0.01, 100]")
    damping_scale: Range = Field(default=DEFAULT_DAMPING_SCALE, description="multiplies the joint damping ratio, within [0.01, 100]")
    marker_jitter_m: float = Field(default=0.002, ge=0.0, le=0.05, description="max arc-length offset of each inner marker (m), [0, 0.05]")

    @model_validator(mode="before")
    @classmethod
    def _absolute_friction_replaced(cls, data):
        if isinstance(data, dict) and "friction" in data:
            raise ValueError("'friction' (an absolute μ range) was replaced by 'friction_scale', a scale of the fiber's "
                             "own friction: write friction_scale: {low: <low/μ>, high: <high/μ>}")
        return data

    @model_validator(mode="after")
    def _bounds(self) -> FiberRandomization:
        for name, lo, hi in (("friction_scale", 0.0, 10.0), ("stiffness_scale", 0.01, 100.0), ("damping_scale", 0.01, 100.0)):
            r = getattr(self, name)
            if r.low < lo or r.high > hi:
                raise ValueError(f"{name} range [{r.low}, {r.high}] must lie within [{lo}, {hi}]")
        return self


LENGTH_TAG = re.compile(r"(?:^|_)(\d+)p(\d+)(?=_|$)")  # "fiber_0p6", "fiber_0p8_stiff": a length in metres
NAME_LENGTH_REL_TOL = 0.05  # a fiber's length_m must be within 5 % of the length its name says


def name_length_m(name: str) -> float | None:
    """The length a fiber's name says (its first ``_<d>p<d>`` token, in m: "fiber_0p8_soft" → 0.8), or None."""
    tag = LENGTH_TAG.search(name)
    return float(f"{tag.group(1)}.{tag.group(2)}") if tag else None


def retag_length(name: str, length_m: float) -> str:
    """``name`` with its length token set to ``length_m`` ("fiber_0p6", 0.8 → "fiber_0p8"; no token: unchanged), for a
    fiber derived from a file with another length (command-line overrides), so the derived fiber's name still holds."""
    tag = LENGTH_TAG.search(name)
    if tag is None:
        return name
    text = f"{length_m:.3f}".rstrip("0").rstrip(".")
    whole, _, frac = text.partition(".")
    start = tag.start(1)
    return name[:start] + f"{whole}p{frac or '0'}" + name[tag.end(2):]


class FiberConfig(StrictModel):
    """An optical fiber (paper §4.2): a 1 mm coated fiber, E = 2.5 GPa, ρ = 1.2 g/cm³, ν = 0.38.

    Every physical field has a range of real materials (bounds in the field descriptions): E from soft silicone
    rubber (1 MPa) to above steel (1 TPa), ρ from foams (50 kg/m³) to above the densest metals (25 000 kg/m³).
    A value outside is a typo, not a fiber, and is refused at load.
    """

    name: str = Field(description="short name, e.g. fiber_0p6")
    length_m: float = Field(ge=0.05, le=5.0, description="fiber length between clip and gripper (m), [0.05, 5]")
    diameter_m: float = Field(default=1.0e-3, ge=1.0e-5, le=0.05, description="outer diameter (m), [1e-5, 0.05]")
    youngs_modulus_pa: float = Field(default=2.5e9, ge=1.0e6, le=1.0e12, description="Young's modulus E (Pa), [1e6, 1e12]")
    density_kg_m3: float = Field(default=1200.0, ge=50.0, le=25000.0, description="density ρ (kg/m³), [50, 25000]")
    poisson_ratio: float = Field(default=0.38, gt=-1.0, lt=0.5, description="Poisson's ratio ν (G = E / (2(1+ν))), (−1, 0.5)")
    friction: float = Field(default=0.3, ge=0.0, le=2.0, description="Coulomb friction coefficient fiber–table μ, [0, 2]")
    damping_ratio: float = Field(default=1.0, gt=0.0, le=10.0, description="damping ratio of the bending joints (1 = critical), (0, 10]")
    n_markers: int = Field(default=13, ge=2, le=64, description="markers at equal arc length, first at the clip, last at the gripper")
    marker_diameter_m: float = Field(default=0.008, ge=1.0e-3, le=0.05, description="visual marker bead diameter (m), [0.001, 0.05]")
    randomization: FiberRandomization = Field(default_factory=FiberRandomization)
    min_bend_radius_m: float | None = Field(
        default=None, gt=0.0, le=1.0,
        description="the fiber is never bent tighter than this (m), (0, 1]; None: 20 x diameter (`min_bend_radius`)")

    @property
    def min_bend_radius(self) -> float:
        """The minimum bend radius (m): ``min_bend_radius_m``, else 20 x the diameter (the rule of thumb for a fiber
        under tension; 10 x when unloaded)."""
        return float(self.min_bend_radius_m) if self.min_bend_radius_m is not None else 20.0 * self.diameter_m

    @model_validator(mode="after")
    def _name_matches_length(self) -> FiberConfig:
        """A ``_<d>p<d>`` token in the name is a length in m and must match ``length_m`` within 5 % (a file named
        fiber_0p8_x with length_m 0.6 is refused wherever it is loaded: models are chosen by length, people by name)."""
        said = name_length_m(self.name)
        if said is not None and abs(self.length_m - said) > NAME_LENGTH_REL_TOL * said:
            raise ValueError(f"name '{self.name}' says {said:g} m (its _<d>p<d> length token) but length_m is "
                             f"{self.length_m:g}: expected {said:g} m within {NAME_LENGTH_REL_TOL:.0%}, or rename the fiber")
        return self

    def friction_range(self, nominal: float | None = None, where: str = "") -> tuple[float, float]:
        """The interval randomised frictions are drawn from: μ × randomization.friction_scale (μ: ``nominal``, default
        the fiber's ``friction``). Past μ's range [0, 2]: a one-line `ConfigError` (checked wherever fibers are
        randomised — a randomised task at load, the rig, synthetic data — not for a fiber that is never randomised)."""
        mu = self.friction if nominal is None else float(nominal)
        scale = self.randomization.friction_scale
        if mu * scale.high > 2.0:
            raise ConfigError(f"{where or 'fiber ' + repr(self.name)}: friction {mu:g} × randomization.friction_scale.high "
                              f"{scale.high:.4g} = {mu * scale.high:.4g} exceeds the friction range [0, 2]: "
                              "lower friction_scale.high")
        return mu * scale.low, mu * scale.high

    @property
    def area_m2(self) -> float:
        """Cross-section area A = π d² / 4."""
        return math.pi * self.diameter_m**2 / 4.0

    @property
    def second_moment_m4(self) -> float:
        """Area moment of inertia I = π d⁴ / 64."""
        return math.pi * self.diameter_m**4 / 64.0

    @property
    def bending_stiffness_nm2(self) -> float:
        """EI (N·m²)."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def torsional_stiffness_nm2(self) -> float:
        """GJ (N·m²), G = E / (2(1+ν)), J = 2I."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio)) * 2.0 * self.second_moment_m4

    @property
    def mass_per_length_kg_m(self) -> float:
        """ρA (kg/m)."""
        return self.density_kg_m3 * self.area_m2


class CameraConfig(StrictModel):
    """A fixed overhead pinhole camera (intrinsics like a Kinect v2 colour camera scaled to the render size).

    The pose given here is what the simulator renders from; the loop does not read it — it uses the
    pose estimated by `coiler calibrate`.
    """

    width_px: int = Field(default=640, ge=64, le=4096)
    height_px: int = Field(default=480, ge=48, le=4096)
    fx_px: float = Field(ge=1.0, le=1.0e5, description="focal length x (px), [1, 1e5]")
    fy_px: float = Field(ge=1.0, le=1.0e5, description="focal length y (px), [1, 1e5]")
    cx_px: float = Field(description="principal point x (px)")
    cy_px: float = Field(description="principal point y (px)")
    position_m: tuple[float, float, float] = Field(description="camera centre in the table frame (m)")
    look_at_m: tuple[float, float, float] = Field(description="point the optical axis passes through (m)")
    up: tuple[float, float, float] = Field(default=(1.0, 0.0, 0.0), description="image-up direction in the table frame")
    near_m: float = Field(default=0.05, gt=0.0, le=10.0, description="near clipping plane (m), (0, 10]")
    far_m: float = Field(default=3.0, gt=0.0, le=100.0, description="far clipping plane (m), (0, 100], > near_m")

    @model_validator(mode="after")
    def _check(self) -> CameraConfig:
        if not (0.0 <= self.cx_px <= self.width_px and 0.0 <= self.cy_px <= self.height_px):
            raise ValueError("principal point must lie inside the image")
        if self.far_m <= self.near_m:
            raise ValueError("far_m must be > near_m")
        return self


class JointLimits(StrictModel):
    """Per-joint limits of the arm (6 values each, SI: rad, rad/s, rad/s², rad/s³)."""

    position_min_rad: tuple[float, float, float, float, float, float]
    position_max_rad: tuple[float, float, float, float, float, float]
    velocity_max_rad_s: tuple[float, float, float, float, float, float]
    acceleration_max_rad_s2: tuple[float, float, float, float, float, float]
    jerk_max_rad_s3: tuple[float, float, float, float, float, float]

    @model_validator(mode="after")
    def _check(self) -> JointLimits:
        for i, (lo, hi) in enumerate(zip(self.position_min_rad, self.position_max_rad)):
            if hi <= lo:
                raise ValueError(f"joint {i}: position_max_rad must be > position_min_rad")
        for name in ("velocity_max_rad_s", "acceleration_max_rad_s2", "jerk_max_rad_s3"):
            for i, v in enumerate(getattr(self, name)):
                if v <= 0:
                    raise ValueError(f"{name} of joint {i} must be > 0")
        return self


class RobotConfig(StrictModel):
    """The UR5 as mounted in the cell: shared by the rig (to build it) and the controllers (kinematics, limits).

    The base pose in the table frame and the TCP offset are cell calibration, known to a real controller too.
    """

    base_position_m: tuple[float, float, float] = Field(description="UR5 base (DH frame 0 origin) in the table frame (m)")
    base_yaw_rad: float = Field(default=0.0, description="rotation of the DH base frame about table z (rad)")
    tcp_offset_m: tuple[float, float, float] = Field(description="TCP (fiber grip point) in the flange (DH frame 6) frame (m)")
    home_rad: tuple[float, float, float, float, float, float] = Field(description="joint configuration at reset (rad)")
    servo_hz: float = Field(default=500.0, ge=10.0, le=2000.0, description="joint command rate (Hz), [10, 2000] (UR e-series 500 Hz, CB 125 Hz)")
    limits: JointLimits

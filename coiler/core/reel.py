"""A reel on the planar cell's table: its configuration and the plain geometry every part needs (no simulator).

A reel is a vertical cylinder fixed on the table top (axis along table z). The fiber is wound around it: its first
turn lies against the reel's surface, a second turn beside the first (outside it, on the table). The rig builds the
body (`sim_rig.reel`), the task checks where it stands (`check_reel_placement`, `wrap_reach_m`), the metrics measure
the winding from the rig's truth (`coiler.reel_metrics`), the winding controller plans around it
(`controllers.winding`).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from coiler.core.config import StrictModel, UnitFloat
from coiler.core.errors import ConfigError

Rgba = tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat]

#: The planar cell's clip (sim_rig.scene draws it): a block of (along, across, height) behind the clamp point.
CLIP_SIZE_M = (0.02, 0.016, 0.008)
#: The clip block ends this far behind the clamp point (clear of the first marker bead, centred on it).
CLIP_GAP_M = 0.006
#: The UR5's base: a cylinder of this radius about its base axis (sim_rig/make_urdf.py; UR5 footprint 149 mm).
UR5_BASE_RADIUS_M = 0.075
#: The shortest free fiber between the last contact with the reel and the gripper: the gripper (its fingers reach
#: ~2 cm around the TCP) holds the end off the reel.
WRAP_TAIL_MIN_M = 0.05


class ReelConfig(StrictModel):
    """A reel: a vertical cylinder on the table top (table frame, m)."""

    center_m: tuple[float, float] = Field(description="axis position on the table (x, y m, table frame)")
    radius_m: float = Field(gt=0.0, le=0.5, description="radius of the cylinder (m), (0, 0.5]")
    height_m: float = Field(default=0.008, gt=0.0, le=0.3, description="height above the table top (m), (0, 0.3]; "
                            "8 mm: low enough that the oblique camera sees the markers wound behind it, and below "
                            "perception's 1 cm occluder margin (with 3 cm the reel hid the far side's markers and the "
                            "sensor was lost, measured on tune_reel_1p0_three_quarter)")
    friction: float = Field(default=0.3, ge=0.0, le=2.0, description="Coulomb coefficient fiber-reel (the product Bullet "
                            "forms with the fiber's coefficient), [0, 2]")
    rgba: Rgba = Field(default=(0.35, 0.45, 0.62, 1.0), description="colour (RGBA 0..1): a blue-grey, far from the red "
                       "marker hues (perception thresholds hue 0-10 / 170-179, saturation >= 120)")
    contact_erp: float = Field(default=0.8, gt=0.0, le=1.0, description="the world's contact error reduction with a reel: "
                               "at Bullet's default (0.2) a fiber pulled against the reel by the gripper sank through it "
                               "(5 cm deep within 2 s); at 0.8 it stayed within 0.5 mm and the force-limited grip gave way "
                               "instead (measured)")
    fiber_segments: int = Field(default=31, ge=12, le=31, description="fiber segments with a reel: 31 (the most the rig "
                                "takes); straight segments stand off a cylinder by R (1/cos a - 1) at their ends, and "
                                "fewer would leave too little of each segment within 1.5 mm of the surface")

    @property
    def center(self) -> np.ndarray:
        return np.asarray(self.center_m, dtype=float)


def _disk_hits_rectangle(center: np.ndarray, radius: float, rect_center: np.ndarray, half: tuple[float, float],
                         yaw: float) -> bool:
    """Whether a disk overlaps a rectangle (centre, half extents, yaw) in the plane."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = center - rect_center
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    nearest = np.clip(local, [-half[0], -half[1]], [half[0], half[1]])
    return bool(np.linalg.norm(local - nearest) < radius)


def check_reel_placement(reel: ReelConfig, clip_m, clip_yaw_rad: float, base_m, fiber_radius_m: float,
                         marker_radius_m: float, where: str) -> None:
    """A one-line `ConfigError` for a reel overlapping the clip (its block, or the fiber's first bead and the fiber
    leaving it) or the UR5's base."""
    c, r = reel.center, reel.radius_m
    clip = np.asarray(clip_m, dtype=float)
    lx, ly, _ = CLIP_SIZE_M
    heading = np.array([math.cos(clip_yaw_rad), math.sin(clip_yaw_rad)])
    block = clip - heading * (0.5 * lx + CLIP_GAP_M)
    if _disk_hits_rectangle(c, r, block, (0.5 * lx, 0.5 * ly), clip_yaw_rad) or \
            np.linalg.norm(c - clip) < r + max(marker_radius_m, fiber_radius_m):
        raise ConfigError(f"{where}: field 'reel': a reel of radius {r:g} m at {tuple(reel.center_m)} overlaps the clip at "
                          f"{tuple(clip.tolist())} (its block and first marker): move it away from the clip")
    base = np.asarray(base_m, dtype=float)[:2]
    gap = float(np.linalg.norm(c - base)) - r - UR5_BASE_RADIUS_M
    if gap < 0.0:
        raise ConfigError(f"{where}: field 'reel': a reel of radius {r:g} m at {tuple(reel.center_m)} overlaps the arm's "
                          f"base at {tuple(base.tolist())} (radius {UR5_BASE_RADIUS_M:g} m) by {-gap * 1e3:.0f} mm")


def wrap_reach_m(reel: ReelConfig, clip_m, wrap_rad: float, fiber_radius_m: float) -> float:
    """The fiber length a wrap of ``wrap_rad`` needs: the tangent from the clip to the reel, the wrapped arc at the
    fiber's centre line (R + r), the second and further turns one fiber diameter further out, and `WRAP_TAIL_MIN_M`."""
    rc = reel.radius_m + fiber_radius_m
    d = float(np.linalg.norm(reel.center - np.asarray(clip_m, dtype=float)))
    tangent = math.sqrt(max(d * d - rc * rc, 0.0))
    turns = wrap_rad / (2.0 * math.pi)
    full = math.floor(turns)
    arc = 0.0
    for k in range(full):  # each full turn one layer out
        arc += 2.0 * math.pi * (rc + 2.0 * fiber_radius_m * k)
    arc += (wrap_rad - 2.0 * math.pi * full) * (rc + 2.0 * fiber_radius_m * full)
    return tangent + arc + WRAP_TAIL_MIN_M


def check_reel_task(reel: ReelConfig, wrap_rad: float, length_m: float, diameter_m: float, min_bend_radius_m: float,
                    where: str) -> None:
    """A one-line `ConfigError` for a reel tighter than the fiber's minimum bend radius, or a wrap the fiber's length
    cannot reach (the clip at the table origin)."""
    if reel.radius_m < min_bend_radius_m:
        raise ConfigError(f"{where}: field 'reel.radius_m': {reel.radius_m:g} m is below the fiber's minimum bend radius "
                          f"{min_bend_radius_m:g} m (min_bend_radius_m): winding would bend it too tightly")
    need = wrap_reach_m(reel, (0.0, 0.0), wrap_rad, 0.5 * diameter_m)
    if need > length_m:
        raise ConfigError(f"{where}: field 'wrap_target_rad': a wrap of {math.degrees(wrap_rad):.0f} deg around a reel of "
                          f"radius {reel.radius_m:g} m needs {need:.3f} m of fiber (lead, turns, {WRAP_TAIL_MIN_M:g} m to the "
                          f"gripper); the fiber is {length_m:g} m long")


def tangent_point_rad(reel: ReelConfig, clip_m, fiber_radius_m: float) -> float:
    """Polar angle (rad, about the reel's axis) where a fiber from the clip first touches the reel, wound
    counter-clockwise: the tangent from the clip to the circle of the fiber's centre line (R + r)."""
    c, rc = reel.center, reel.radius_m + fiber_radius_m
    rel = np.asarray(clip_m, dtype=float) - c
    d = float(np.linalg.norm(rel))
    if d <= rc:
        raise ConfigError(f"reel at {tuple(reel.center_m)}: the clip lies within its radius")
    return math.atan2(rel[1], rel[0]) + math.acos(rc / d)


def wound_polyline(reel: ReelConfig, clip_m, length_m: float, wrap_rad: float, fiber_radius_m: float,
                   step_m: float = 0.002) -> np.ndarray:
    """The taut wound fiber (K, 2): straight from the clip to the tangent point, counter-clockwise around the reel by
    ``wrap_rad`` (each turn one diameter further out), then straight along the tangent to its end (its whole length)."""
    c, rc = reel.center, reel.radius_m + fiber_radius_m
    clip = np.asarray(clip_m, dtype=float)
    th0 = tangent_point_rad(reel, clip, fiber_radius_m)
    touch = c + rc * np.array([math.cos(th0), math.sin(th0)])
    lead = float(np.linalg.norm(touch - clip))
    pts = [clip + (touch - clip) * t for t in np.linspace(0.0, 1.0, max(2, int(lead / step_m)), endpoint=False)]
    s, th = lead, 0.0
    while th < wrap_rad and s < length_m:
        r = rc + 2.0 * fiber_radius_m * math.floor(th / (2.0 * math.pi))
        pts.append(c + r * np.array([math.cos(th0 + th), math.sin(th0 + th)]))
        th += step_m / r
        s += step_m
    last = pts[-1]
    tail = max(length_m - s, 0.0)
    tangent = np.array([-math.sin(th0 + th), math.cos(th0 + th)])
    pts += [last + tangent * t for t in np.linspace(step_m, tail, max(1, int(tail / step_m)))] if tail > step_m else []
    return np.asarray(pts)


def at_arclengths(polyline: np.ndarray, s_m: np.ndarray) -> np.ndarray:
    """Points (len(s), d) of a polyline at arc lengths ``s_m`` from its start (clamped to its length)."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    return np.stack([np.interp(s_m, cum, polyline[:, k]) for k in range(polyline.shape[1])], axis=1)


def taut_gripper_pose(reel: ReelConfig, clip_m, length_m: float, wrap_rad: float, fiber_radius_m: float) -> tuple[float, float, float]:
    """(x, y, yaw) of the gripper holding the end of the taut wound fiber (`wound_polyline`): yaw along its tail."""
    line = wound_polyline(reel, clip_m, length_m, wrap_rad, fiber_radius_m)
    d = line[-1] - line[-2]
    return float(line[-1, 0]), float(line[-1, 1]), math.atan2(d[1], d[0])


def check_layout_clear(reel: ReelConfig, length_m: float, curvatures_1_m, fiber_radius_m: float, where: str) -> None:
    """A one-line `ConfigError` when the initial arc (from the clip at the origin along +x) of any of ``curvatures_1_m``
    would lie in the reel: the rig cannot lay a fiber through a body."""
    s = np.linspace(0.0, length_m, 400)
    for k in curvatures_1_m:
        if abs(k) < 1e-9:
            xy = np.column_stack([s, np.zeros_like(s)])
        else:
            xy = np.column_stack([np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k])
        gap = float((np.linalg.norm(xy - reel.center, axis=1) - reel.radius_m - fiber_radius_m).min())
        if gap < 0.002:
            raise ConfigError(f"{where}: field 'initial': the starting arc of curvature {k:g} 1/m passes {gap * 1e3:.1f} mm "
                              f"from the reel's surface (at least 2 mm): choose another curvature or move the reel")

"""The reel in the planar rig (sim_rig.reel): a body the fiber touches and cannot pass through, a second turn beside the
first, drawn by the camera, and never taken for markers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coiler.core.config import config_root, load
from coiler.core.reel import ReelConfig
from perception.config import PerceptionConfig
from perception.detection import MarkerDetector
from sim_rig.config import RigConfig
from sim_rig.contact import self_clearance_m
from sim_rig.reel import set_reel_visible, with_reel
from sim_rig.rig import SimRig, load_rig_config

R_FIBER = 0.0005


def _spiral(reel: ReelConfig, length_m: float, segment_m: float, n=2000) -> np.ndarray:
    """A fiber leaving the clip (origin, along +x) wound counter-clockwise onto ``reel`` (centred straight above the
    clip), laid as the fiber's straight segments lie: their nodes stand off by r (1/cos a - 1) (tan a = l / 2r) where
    their middles touch, so each turn lies one diameter plus that stand-off outside the one before."""
    rc = reel.radius_m + R_FIBER
    standoff = rc * (1.0 / math.cos(math.atan(0.5 * segment_m / rc)) - 1.0)
    pts = []
    th, s, step = 0.0, 0.0, length_m / n
    while s < length_m:
        r0 = rc + (2 * R_FIBER + standoff) * th / (2 * math.pi)
        r = r0 / math.cos(math.atan(0.5 * segment_m / r0)) + 0.0002
        pts.append((reel.center_m[0] + r * math.sin(th), reel.center_m[1] - r * math.cos(th), R_FIBER))
        th += step / r
        s += step
    return np.array(pts)


def test_with_reel_gives_the_fiber_self_contact_and_a_reel_needs_it():
    base = load_rig_config(None)
    reel = ReelConfig(center_m=(0.3, 0.1), radius_m=0.05)
    cfg = with_reel(base, reel)
    assert cfg.reel == reel and cfg.fiber_model.self_collision and cfg.fiber_model.contact_every == 1
    assert cfg.fiber_model.segments == reel.fiber_segments
    assert with_reel(base, None) == base and base.reel is None
    with pytest.raises(ValueError, match="self-contact"):
        RigConfig(reel=reel)


def test_a_wound_fiber_stays_out_of_the_reel_and_its_second_turn_beside_the_first():
    """1.6 turns laid on a 4 cm reel, settled 1 s: no point of the fiber inside the reel, turns apart by a diameter."""
    reel = ReelConfig(center_m=(0.0, 0.0418 + R_FIBER), radius_m=0.04)
    rig = SimRig.from_names(fiber="fiber_0p6", rig_config=with_reel(load_rig_config(None), reel))
    try:
        rig.reset(0, layout_m=_spiral(reel, 0.6, 0.6 / reel.fiber_segments))
        for _ in range(120):
            rig._physics_step(hold=True)
        nodes = rig.truth().fiber_nodes_m
        d = np.linalg.norm(nodes[:, :2] - np.asarray(reel.center_m), axis=1) - reel.radius_m - R_FIBER
        assert d.min() > -0.3e-3, d.min()  # the segments' ends stand off the cylinder; none inside it
        assert self_clearance_m(nodes[:-1], 2 * R_FIBER) > -0.1e-3  # the gripper holds the last segment where it was laid
        theta = np.unwrap(np.arctan2(nodes[:, 1] - reel.center_m[1], nodes[:, 0] - reel.center_m[0]))
        assert abs(theta[-1] - theta[0]) > 1.4 * 2 * math.pi  # still wound
    finally:
        rig.close()


@pytest.fixture(scope="module")
def two_frames():
    """One rig state with a reel beside the fiber (nothing touches it), rendered with the reel hidden and drawn."""
    reel = ReelConfig(center_m=(0.35, 0.10), radius_m=0.06, height_m=0.04)
    rig = SimRig.from_names(fiber="fiber_0p6", rig_config=with_reel(load_rig_config(None), reel))
    try:
        rig.reset(0)
        set_reel_visible(rig.client, rig.reel_id, reel, False)
        plain = rig.capture()
        set_reel_visible(rig.client, rig.reel_id, reel, True)
        return reel, ((plain, rig.camera), (rig.capture(), rig.camera))
    finally:
        rig.close()


def test_the_camera_draws_the_reel(two_frames):
    reel, ((plain, _), (with_reel_frame, camera)) = two_frames
    top = camera.project(np.array([[reel.center_m[0], reel.center_m[1], reel.height_m]]))[0]
    u, v = np.round(top).astype(int)
    assert not np.array_equal(plain.rgb[v, u], with_reel_frame.rgb[v, u])
    assert with_reel_frame.depth_m[v, u] < plain.depth_m[v, u] - 0.03  # the reel's top is nearer than the table


def test_perception_does_not_take_the_reel_for_markers(two_frames):
    """The detector finds the same blobs with and without the reel, none on its top or edge."""
    reel, ((plain, camera), (with_reel_frame, _)) = two_frames
    perception = load(PerceptionConfig, config_root() / "perception.yaml")
    detector = MarkerDetector(perception.detection, expected_area_px=20.0)
    a, b = detector.detect(plain.rgb, plain.depth_m), detector.detect(with_reel_frame.rgb, with_reel_frame.depth_m)
    assert len(a) >= 12 and len(a) == len(b)
    np.testing.assert_allclose(a.uv_px, b.uv_px, atol=1e-9)
    ring = np.array([[reel.center_m[0] + reel.radius_m * math.cos(t), reel.center_m[1] + reel.radius_m * math.sin(t), z]
                     for t in np.linspace(0, 2 * math.pi, 36) for z in (0.0, reel.height_m)])
    box = camera.project(ring)
    lo, hi = np.floor(box.min(axis=0)).astype(int), np.ceil(box.max(axis=0)).astype(int)
    assert not detector.mask(with_reel_frame.rgb)[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].any()
    assert not np.array_equal(plain.rgb[lo[1]:hi[1], lo[0]:hi[0]], with_reel_frame.rgb[lo[1]:hi[1], lo[0]:hi[0]])

"""Reel metrics (coiler.reel_metrics) on constructed geometry with known answers: a fiber laid straight onto a reel,
around an arc of known angle and radius, and off along the tangent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coiler.core.reel import ReelConfig
from coiler.reel_metrics import CONTACT_GAP_M, ReelMonitor, min_bend_radius_m, wrap_state

R_F = 0.0005
REEL = ReelConfig(center_m=(0.10, 0.0805), radius_m=0.08)


def _wound(wrap_rad: float, layer_step_m: float = 2 * R_F, bump=None, step=0.0005, lead=True) -> np.ndarray:
    """Straight along +x to the reel's bottom (``lead``; else the fiber starts there), counter-clockwise around it by
    ``wrap_rad`` (each turn ``layer_step_m`` further out), then 0.1 m along the tangent. ``bump``: (from, to, dr) angles
    (rad) where the arc stands dr off."""
    c, rc = REEL.center, REEL.radius_m + R_F
    pts = [(x, 0.0) for x in np.arange(0.0, c[0], step)] if lead else []
    th = np.arange(0.0, wrap_rad, step / rc)
    r = rc + layer_step_m * np.floor(th / (2 * math.pi))  # one layer further out per turn
    if bump is not None:
        r = r + np.where((th >= bump[0]) & (th < bump[1]), bump[2], 0.0)
    pts += list(zip(c[0] + r * np.sin(th), c[1] - r * np.cos(th)))
    end = np.array([c[0] + r[-1] * math.sin(wrap_rad), c[1] - r[-1] * math.cos(wrap_rad)])
    tangent = np.array([math.cos(wrap_rad), math.sin(wrap_rad)])
    pts += [tuple(end + t * tangent) for t in np.arange(step, 0.1, step)]
    xy = np.array(pts)
    return np.column_stack([xy, np.full(len(xy), R_F)])


def _approach_rad(rc: float) -> float:
    """The angle a tangent line stays within the contact gap of a circle of radius rc: acos(rc / (rc + gap))."""
    return math.acos(rc / (rc + CONTACT_GAP_M))


@pytest.mark.parametrize("wrap", [math.pi / 2, math.pi, 1.25 * math.pi])
def test_wrap_angle_and_full_contact_of_an_arc(wrap):
    rc = REEL.radius_m + R_F
    st = wrap_state(_wound(wrap), REEL, R_F)
    expected = wrap + 2 * _approach_rad(rc)  # the straight legs touch within 1.5 mm over acos(rc/(rc+gap)) each
    assert st.wrap_rad == pytest.approx(expected, abs=math.radians(0.5))
    assert st.contact_fraction == pytest.approx(1.0, abs=1e-3)
    assert st.min_bend_radius_m == pytest.approx(rc, rel=0.01)


def test_a_second_turn_beside_the_first_counts_as_contact():
    """1.5 turns from the reel's bottom (no lead for the second turn to cross): the second turn rests on the first."""
    wrap = 3 * math.pi
    st = wrap_state(_wound(wrap, lead=False), REEL, R_F)
    rc2 = REEL.radius_m + 3 * R_F  # the second turn's centre line; the first turn beneath it counts as its surface
    assert st.wrap_rad == pytest.approx(wrap + math.acos(rc2 / (rc2 + CONTACT_GAP_M)), abs=math.radians(0.5))
    assert st.contact_fraction == pytest.approx(1.0, abs=1e-3)


def test_contact_fraction_of_an_arc_lifted_off_over_a_known_angle():
    """A quarter of a half turn stands 5 mm off: the fraction is the touching length over the wrapped length."""
    rc, dr = REEL.radius_m + R_F, 0.005
    st = wrap_state(_wound(math.pi, bump=(1.0, 1.0 + math.pi / 4, dr)), REEL, R_F)
    leg = math.sqrt((rc + CONTACT_GAP_M) ** 2 - rc ** 2)  # each straight leg's length within the gap
    touching = 2 * leg + rc * (math.pi - math.pi / 4) + 2 * CONTACT_GAP_M  # + the radial steps' first 1.5 mm
    wrapped = 2 * leg + rc * (math.pi - math.pi / 4) + (rc + dr) * math.pi / 4 + 2 * dr
    assert st.contact_fraction == pytest.approx(touching / wrapped, abs=0.005)
    assert st.wrapped_length_m == pytest.approx(wrapped, rel=0.005)


def test_no_contact():
    line = np.column_stack([np.linspace(0, 0.5, 50), np.full(50, -0.05), np.full(50, R_F)])
    st = wrap_state(line, REEL, R_F)
    assert st.wrap_rad == 0.0 and st.contact_fraction == 0.0 and st.min_bend_radius_m == math.inf


def test_bend_radius_of_nodes_on_a_circle_and_of_a_kink():
    rho = 0.03
    th = np.linspace(0, 2.0, 25)
    circle = np.column_stack([rho * np.cos(th), rho * np.sin(th), np.zeros_like(th)])
    assert min_bend_radius_m(circle) == pytest.approx(rho, rel=1e-9)
    kink = np.array([[0, 0, 0], [0.01, 0, 0], [0.01 + 0.01 * math.cos(1.0), 0.01 * math.sin(1.0), 0]])
    assert min_bend_radius_m(kink) == pytest.approx(0.01 / (2 * math.sin(0.5)), rel=1e-9)


def _monitor_run(wraps_deg, dt=0.1, bend_nodes=None, clamp_gap=0.0):
    mon = ReelMonitor(REEL, R_F, math.pi, 0.02)
    for k, w in enumerate(wraps_deg):
        nodes = _wound(math.radians(w)) if bend_nodes is None or k != 3 else bend_nodes
        mon.sample(k * dt, nodes, clamp_gap)
    return mon


def test_success_needs_the_wrap_held_and_nothing_violated():
    approach = math.degrees(2 * _approach_rad(REEL.radius_m + R_F))
    near = [180 - approach + 3] * 12  # measured wrap 3 deg over the target, held 1.1 s
    out = _monitor_run([90, 120, 150] + near).summary(hold_s=1.0, time_limit_s=30.0, stopped=False)
    assert out["success"], out
    assert out["reel"]["wrap_error_deg"] == pytest.approx(3.0, abs=0.5)
    assert not _monitor_run([90, 120, 150] + near[:8]).summary(1.0, 30.0, False)["success"]  # held 0.7 s only
    assert not _monitor_run([90, 120, 150] + near).summary(1.0, 30.0, stopped=True)["success"]
    assert not _monitor_run([90, 120, 150] + near).summary(1.0, 0.5, False)["success"]  # after the time limit
    far = _monitor_run([90, 120, 150] + [180 - approach + 15] * 12).summary(1.0, 30.0, False)
    assert not far["success"] and far["reel"]["wrap_error_deg"] == pytest.approx(15.0, abs=0.5)
    kinked = np.array([[0, 0, R_F], [0.01, 0, R_F], [0.01 + 0.01 * math.cos(1.0), 0.01 * math.sin(1.0), R_F]])
    bent = _monitor_run([90, 120, 150] + near, bend_nodes=kinked).summary(1.0, 30.0, False)
    assert not bent["success"] and bent["reel"]["bend_radius_violation"] and "bend radius" in bent["reason"]
    stretched = _monitor_run([90, 120, 150] + near, clamp_gap=0.004).summary(1.0, 30.0, False)
    assert not stretched["success"] and stretched["reel"]["overstretched"]


def test_straight_segments_touching_the_reel_at_their_middles_are_in_contact():
    """The simulated fiber's segments (3.2 cm) wound tangent to the reel: their ends stand 1.6 mm off, yet the fiber they
    stand for lies on the reel all along (a chain of chords through the same nodes, 5 mm further out, does not)."""
    rc, ell = REEL.radius_m + R_F, 1.0 / 31
    alpha = math.atan(0.5 * ell / rc)
    th0 = -math.pi / 2 - alpha  # nodes on the circle rc / cos(alpha), first node just before the reel's bottom
    th = th0 + 2 * alpha * np.arange(12)
    for extra, expect in ((0.0, 1.0), (0.005, 0.0)):
        r = rc / math.cos(alpha) + extra
        nodes = np.column_stack([REEL.center[0] + r * np.cos(th), REEL.center[1] + r * np.sin(th), np.full(len(th), R_F)])
        st = wrap_state(nodes, REEL, R_F)
        assert st.contact_fraction == pytest.approx(expect, abs=0.02)
        if expect:
            assert st.wrap_rad == pytest.approx(th[-1] - th[0], abs=math.radians(1.0))

"""Ordering and identity through occlusion, spurious blobs and a self-crossing (synthetic detections, table frame)."""

from __future__ import annotations

import numpy as np
import pytest
from perception_scene import fiber_chain, wavy_fiber

from coiler.core.types import SensorStatus
from perception.config import TrackingConfig
from perception.tracking import MarkerTracker

S = 0.05  # arc spacing (0.6 m fiber)
N = 13


def _tracker() -> MarkerTracker:
    return MarkerTracker(TrackingConfig(), S, (0.0, 0.0))


def _shuffled(points, rng, noise_m=0.0003):
    """Detections as a camera gives them: unordered, with centroid noise."""
    order = rng.permutation(len(points))
    return points[order] + rng.normal(0.0, noise_m, (len(points), 2)), order


def _moving_fiber(t: int) -> np.ndarray:
    """A fiber whose gripper end is dragged sideways: link angles grow with t (≈ 3–6 mm per frame at the end)."""
    k = np.arange(N - 1)
    angles = 0.25 * np.sin(2 * np.pi * k / (N - 1) + 0.05 * t) + 0.006 * t * (k / (N - 1)) ** 2
    return fiber_chain(N, S, angles)


def test_initial_ordering_from_the_clip_on_unordered_detections():
    rng = np.random.default_rng(0)
    truth = wavy_fiber(N, S, 0.4, 0.7)
    det, _ = _shuffled(truth, rng)
    res = _tracker().update(det, np.ones(N))
    assert res.status == SensorStatus.OK
    np.testing.assert_allclose(res.positions_m, truth, atol=0.002)


def test_identity_kept_through_occlusion_of_three_consecutive_markers():
    rng = np.random.default_rng(1)
    tr = _tracker()
    hidden_windows = {range(10, 25): [5, 6, 7], range(35, 50): [10, 11, 12]}
    for t in range(70):
        truth = _moving_fiber(t)
        hidden = next((h for w, h in hidden_windows.items() if t in w), [])
        visible = np.setdiff1d(np.arange(N), hidden)
        det, order = _shuffled(truth[visible], rng)
        res = tr.update(det, np.ones(len(det)))
        err = np.linalg.norm(res.positions_m - truth, axis=1)
        seen = res.confidence > 0
        np.testing.assert_array_equal(np.nonzero(~seen)[0], hidden)
        # every seen marker carries its own detection (identity), within the centroid noise
        assert np.all(err[seen] < 0.002), (t, err.round(4))
        # filled-in markers stay near the truth (previous shape + arc length), no wild guesses
        assert np.all(err[~seen] < 0.012), (t, err.round(4))
        assert res.status == (SensorStatus.DEGRADED if hidden else SensorStatus.OK)


def _dragged_end(t: int) -> np.ndarray:
    """The gripper end swept sideways fast: the last links turn by up to 0.9 rad over 30 frames (≈ 6 mm/frame at the end)."""
    k = np.arange(N - 1)
    angles = 0.15 * np.sin(2 * np.pi * k / (N - 1)) + 0.03 * t * np.clip(k - 6, 0, None) / 5
    return fiber_chain(N, S, angles)


def test_hermite_fill_of_a_circular_arc_is_close():
    """Independent truth: markers on a circle of radius 0.25 m (the rig's initial arc); 1–3 hidden inner markers."""
    radius = 0.25
    theta = np.arange(N) * S / radius
    truth = np.column_stack([radius * np.sin(theta), radius * (1 - np.cos(theta))])
    for hidden in ([6], [5, 6], [4, 5, 6]):
        tr = _tracker()
        tr.update(truth, np.ones(N))
        keep = np.setdiff1d(np.arange(N), hidden)
        res = tr.update(truth[keep], np.ones(len(keep)))
        err = np.linalg.norm(res.positions_m - truth, axis=1)
        assert err[hidden].max() < 0.001, (hidden, err.round(5))


def test_gripper_anchor_carries_a_hidden_fiber_end():
    """The arm hides markers 10–12 while dragging the end; the gripper position from kinematics anchors the fill-in."""
    rng = np.random.default_rng(5)
    with_anchor, without = _tracker(), _tracker()
    worst = {"anchor": 0.0, "none": 0.0}
    for t in range(30):
        truth = _dragged_end(t)
        hidden = [10, 11, 12] if t >= 5 else []
        visible = np.setdiff1d(np.arange(N), hidden)
        det, _ = _shuffled(truth[visible], rng)
        a = with_anchor.update(det, np.ones(len(det)), end_xy_m=truth[12])
        b = without.update(det, np.ones(len(det)))
        worst["anchor"] = max(worst["anchor"], np.linalg.norm(a.positions_m - truth, axis=1).max())
        worst["none"] = max(worst["none"], np.linalg.norm(b.positions_m - truth, axis=1).max())
        if hidden:
            assert np.all(a.confidence[hidden] == 0.0) and a.status == SensorStatus.DEGRADED
    assert worst["anchor"] < 0.010, worst  # a 15 cm stretch bending by ~0.75 rad while hidden
    assert worst["none"] > 2 * worst["anchor"], worst  # the anchor is what makes the difference


def test_spurious_blobs_near_markers_do_not_steal_identities():
    """Blobs beside seen markers never replace them; one beside a briefly hidden marker is not taken for it."""
    rng = np.random.default_rng(2)
    tr = _tracker()
    for t in range(40):
        truth = _moving_fiber(t)
        clutter = np.array([truth[4] + [0.0, 0.012], 0.5 * (truth[8] + truth[9]) + [0.004, 0.0], [0.3, 0.3]])
        hidden = [4] if 15 <= t < 21 else []  # marker 4 hidden for 6 frames, a blob 12 mm beside it
        visible = np.setdiff1d(np.arange(N), hidden)
        det, _ = _shuffled(np.vstack([truth[visible], clutter]), rng)
        res = tr.update(det, np.ones(len(det)))
        err = np.linalg.norm(res.positions_m - truth, axis=1)
        assert np.all(err[res.confidence > 0] < 0.002), (t, err.round(4))
        if hidden:
            assert res.confidence[4] == 0.0


def test_a_marker_that_reappears_away_from_its_fill_in_is_taken_back():
    """Hidden for long while its stretch bends, a marker reappears 2 cm from its estimate: re-acquired, not lost."""
    tr = _tracker()
    straight = fiber_chain(N, S, np.zeros(N - 1))
    tr.update(straight, np.ones(N))
    keep = np.setdiff1d(np.arange(N), [2])
    for _ in range(30):
        tr.update(straight[keep], np.ones(len(keep)))
    moved = straight.copy()
    moved[2] += [0.0, 0.02]  # reappears 2 cm aside (the neighbours still allow it: chord 53.9 mm < 57.5 mm)
    res = tr.update(moved, np.ones(N))
    assert res.status == SensorStatus.OK and res.confidence[2] == 1.0
    np.testing.assert_allclose(res.positions_m, moved, atol=1e-9)


def _loop_fiber(t: int) -> np.ndarray:
    """Markers 0–6 straight along +x; the rest turns back in a loop whose tail sweeps across the straight part."""
    angles = np.zeros(N - 1)
    turn = np.radians([90.0, 150.0, 200.0, 240.0, 260.0, 270.0])
    angles[6:] = turn - np.radians(1.0) * t  # the loop swings (tail ≈ 3.5 mm/frame) across the straight part
    return fiber_chain(N, S, angles)


def test_self_crossing_does_not_swap_identities():
    rng = np.random.default_rng(4)
    tr = _tracker()
    closest = np.inf
    for t in range(60):
        truth = _loop_fiber(t)
        d = np.linalg.norm(truth[:8, None] - truth[None, 9:], axis=2)
        closest = min(closest, d.min())
        # beads closer than a bead diameter merge into one blob at their midpoint
        pts = [truth[k] for k in range(N)]
        keep = np.ones(N, bool)
        for i in range(N):
            for j in range(i + 2, N):
                if keep[i] and keep[j] and np.linalg.norm(truth[i] - truth[j]) < 0.008:
                    pts[i] = 0.5 * (truth[i] + truth[j])
                    keep[j] = False
        det, _ = _shuffled(np.array(pts)[keep], rng)
        res = tr.update(det, np.ones(len(det)))
        err = np.linalg.norm(res.positions_m - truth, axis=1)
        assert np.all(err < 0.006), (t, err.round(4))
    assert closest < 0.002  # the scenario really did bring two distant markers on top of each other


def test_long_blackout_is_lost_then_reinitialises():
    tr = _tracker()
    truth = wavy_fiber(N, S, 0.3, 0.0)
    assert tr.update(truth, np.ones(N)).status == SensorStatus.OK
    for _ in range(TrackingConfig().max_hidden_frames + 2):
        res = tr.miss("black frame")
        assert res.status == SensorStatus.LOST and np.all(res.confidence == 0)
    assert not tr.initialised
    res = tr.update(truth[::-1].copy(), np.ones(N))
    assert res.status == SensorStatus.OK
    np.testing.assert_allclose(res.positions_m, truth, atol=1e-9)


def test_too_few_markers_is_lost():
    truth = wavy_fiber(N, S, 0.3, 0.0)
    tr = _tracker()
    tr.update(truth, np.ones(N))
    res = tr.update(truth[:4], np.ones(4))
    assert res.status == SensorStatus.LOST and "4 blobs" in res.reason


def test_bad_spacing_is_rejected_at_setup():
    with pytest.raises(ValueError, match="spacing_m"):
        MarkerTracker(TrackingConfig(), 0.0, (0.0, 0.0))


def test_long_hidden_stretch_between_known_markers_stays_degraded_but_an_extrapolated_end_is_lost():
    truth = wavy_fiber(N, S, 0.3, 0.0)
    limit = TrackingConfig().max_hidden_frames
    inner = MarkerTracker(TrackingConfig(interior_fill="memory"), S, (0.0, 0.0))
    curve, tail = _tracker(), _tracker()  # default interior fill: Hermite curve through the known neighbours
    for tr in (inner, curve, tail):
        tr.update(truth, np.ones(N))
    keep_inner = np.setdiff1d(np.arange(N), [6, 7])
    keep_tail = np.arange(N - 2)  # the last two hidden: more than max_unanchored_tail = 1
    for _ in range(limit + 5):
        a = inner.update(truth[keep_inner], np.ones(len(keep_inner)))
        h = curve.update(truth[keep_inner], np.ones(len(keep_inner)))
        b = tail.update(truth[keep_tail], np.ones(len(keep_tail)))
    assert a.status == SensorStatus.DEGRADED and h.status == SensorStatus.DEGRADED
    np.testing.assert_allclose(a.positions_m, truth, atol=1e-6)  # static fiber: the remembered shape is exact
    assert np.linalg.norm(h.positions_m - truth, axis=1).max() < 0.0015  # the smooth curve: close
    assert b.status == SensorStatus.LOST and "extrapolated" in b.reason
    # with the gripper position given, the same tail is anchored and not lost
    anchored = _tracker()
    anchored.update(truth, np.ones(N))
    for _ in range(limit + 5):
        c = anchored.update(truth[keep_tail], np.ones(len(keep_tail)), end_xy_m=truth[-1])
    assert c.status == SensorStatus.DEGRADED and c.confidence[-1] == 0.0
    np.testing.assert_allclose(c.positions_m, truth, atol=1e-6)


@pytest.mark.parametrize("radius_m", [0.09, 0.07])
def test_initial_ordering_of_a_coil_that_overlaps_itself(radius_m):
    """A coil of 350–450° (the later markers lie beside the first ones) is ordered from the clip on the first frame."""
    rng = np.random.default_rng(8)
    truth = fiber_chain(N, S, np.arange(N - 1) * S / radius_m)
    det, _ = _shuffled(truth, rng)
    res = _tracker().update(det, np.ones(N))
    assert res.status == SensorStatus.OK
    np.testing.assert_allclose(res.positions_m, truth, atol=0.002)


def test_partly_hidden_last_bead_leans_on_the_gripper_position():
    """A half-visible last bead (weight 0.5) whose centroid is biased by 2 mm: halfway to the gripper's position."""
    truth = wavy_fiber(N, S, 0.3, 0.0)
    tr = _tracker()
    tr.update(truth, np.ones(N), end_xy_m=truth[-1])
    det = truth.copy()
    det[-1] += [0.002, 0.0]
    w = np.ones(N)
    w[-1] = 0.5
    res = tr.update(det, w, end_xy_m=truth[-1])
    np.testing.assert_allclose(res.positions_m[-1], truth[-1] + [0.001, 0.0], atol=1e-9)
    assert res.confidence[-1] == 0.5 and res.status == SensorStatus.DEGRADED


def test_clip_heading_shapes_the_fill_in_next_to_the_clip():
    """Markers 1–3 hidden while the fiber bends at the clip: the clamp's known heading (+x) gives the curve's start."""
    def bent(t):  # an arc leaving the clip along +x whose curvature grows with t
        return fiber_chain(N, S, (np.arange(N - 1) + 0.5) * S * (1.0 + 0.1 * t))

    errs = {}
    for heading in (None, 0.0):
        tr = MarkerTracker(TrackingConfig(), S, (0.0, 0.0), clip_heading_rad=heading)
        tr.update(bent(0), np.ones(N))
        keep = np.setdiff1d(np.arange(N), [1, 2, 3])
        for t in range(1, 15):
            truth = bent(t)
            res = tr.update(truth[keep], np.ones(len(keep)))
        errs[heading] = np.linalg.norm(res.positions_m - truth, axis=1)[1:4].max()
    assert errs[0.0] < 0.003 and errs[0.0] < 0.5 * errs[None], errs


def test_a_shifted_identity_is_recovered_by_ordering_afresh_from_the_clip():
    """After a violent event the track holds markers 3.. on the beads of 1..: the unexplained beads trigger a re-order."""
    truth = wavy_fiber(N, S, 0.3, 0.0)
    tr = _tracker()
    tr.update(truth, np.ones(N))
    shifted = truth.copy()
    shifted[3:] = truth[1:-2]  # the state such an event leaves (markers 1, 2 squeezed in by the fill-in)
    shifted[1:3] = truth[0] + (truth[1] - truth[0]) * np.array([[1 / 3], [2 / 3]])
    tr._pos, tr._vel = shifted, np.zeros((N, 2))  # noqa: SLF001 - put the tracker into the failure state
    tr._history.clear()
    res = tr.update(truth, np.ones(N))
    np.testing.assert_allclose(res.positions_m, truth, atol=1e-9)
    assert res.status == SensorStatus.OK

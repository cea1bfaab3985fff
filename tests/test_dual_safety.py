"""The two-arm cell's safety rules against hand-made tick contexts, and the path driver's geometry helpers."""

import numpy as np
import pytest

from coiler.core.geometry import rotation_log, rotvec_matrix
from coiler.core.types import Keypoints, SensorStatus
from coiler.dual_path import segment_distance_m
from coiler.safety import (
    GripperSlipRule,
    OverstretchRule,
    SafetyConfig,
    StopKind,
    TableClearanceRule,
    TcpHeightRule,
    TickContext,
    default_rules,
    dual_rules,
)

N, L = 13, 0.6


def ctx(g0=(-0.2, 0.3, 0.4), g1=(0.2, 0.3, 0.4), positions=None, conf=None, lost=False):
    g = np.array([g0, g1], float)
    pos = positions if positions is not None else g[0] + np.linspace(0, 1, N)[:, None] * (g[1] - g[0])
    kp = Keypoints(pos, np.ones(N) if conf is None else conf, SensorStatus.LOST if lost else SensorStatus.OK, 0.0)
    return TickContext(0, g[0], kp, pos, lost, gripper_positions_m=g)


def test_dual_rules_have_no_height_band_but_the_table_floor():
    rules = dual_rules(SafetyConfig(), N, L, realtime=False)
    names = [r.name for r in rules]
    assert names[:3] == ["table_clearance", "overstretch", "gripper_slip"]
    assert not any(isinstance(r, TcpHeightRule) for r in rules)
    shared = [r.name for r in default_rules(SafetyConfig(), _planar_target(), realtime=False)][3:]
    assert names[3:] == shared  # sensor, model, command, motion rules as the planar cell's


def _planar_target():
    from coiler.core.types import ControlTarget
    return ControlTarget(np.zeros((N, 2)), np.ones(N), np.zeros(2), L, -np.ones(2), np.ones(2))


def test_gripper_to_gripper_overstretch_in_3d():
    rule = OverstretchRule(None, L, 0.98)
    assert rule.check(ctx(g0=(-0.29, 0.3, 0.4), g1=(0.29, 0.3, 0.4))) is None  # 0.58 m < 0.588 m
    # 0.58 m along x, but 0.1 m apart in z too: 0.5886 m, beyond 0.98 L
    v = rule.check(ctx(g0=(-0.29, 0.3, 0.45), g1=(0.29, 0.3, 0.35)))
    assert v.stop is StopKind.PROTECTIVE and "grippers 0.589 m apart" in v.reason


def test_table_floor_for_either_tcp():
    rule = TableClearanceRule(0.0)
    assert rule.check(ctx(g1=(0.2, 0.3, 0.001))) is None
    v = rule.check(ctx(g1=(0.2, 0.3, -0.002)))
    assert v.stop is StopKind.PROTECTIVE and "arm 1" in v.reason and "below the table top" in v.reason


@pytest.mark.parametrize("arm, marker", [(0, 1), (1, N - 2)])
def test_slip_at_either_gripper(arm, marker):
    rule = GripperSlipRule(L / (N - 1), 0.01, 2, held=((1, 0), (N - 2, 1)))
    base = ctx()
    pos = base.positions_m.copy()
    pos[marker, 2] -= 0.08  # the neighbour of the held end hangs 8 cm below: 87 mm from its TCP, spacing 50 mm
    assert rule.check(ctx(positions=pos)).stop is None
    hidden = np.ones(N)
    hidden[marker] = 0.0
    assert rule.check(ctx(positions=pos, conf=hidden)) is None  # not seen: the count is kept
    v = rule.check(ctx(positions=pos))
    assert v.stop is StopKind.PROTECTIVE and f"marker {marker} " in v.reason
    rule.reset()
    assert rule.check(base) is None


def test_rotvec_and_segment_distance_against_references():
    rng = np.random.default_rng(0)
    for _ in range(20):
        rv = rng.normal(size=3)
        rv *= rng.uniform(0.0, 3.0) / np.linalg.norm(rv)
        R = rotvec_matrix(rv)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(rotation_log(R), rv, atol=1e-9)
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        s = np.linspace(0, 1, 401)
        brute = np.min(np.linalg.norm((p0 + s[:, None] * (p1 - p0))[:, None] - (q0 + s[:, None] * (q1 - q0))[None], axis=2))
        assert segment_distance_m(p0, p1, q0, q1) <= brute + 1e-12 and brute - segment_distance_m(p0, p1, q0, q1) < 5e-3
    assert segment_distance_m(np.zeros(3), np.array([1.0, 0, 0]), np.array([0.5, 1.0, 0]), np.array([0.5, 1.0, 2.0])) == pytest.approx(1.0)

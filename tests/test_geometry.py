"""coiler.core.geometry against independent truth: scipy's Rotation, known rotations, round trips, near-π and near-0
angles, and the float (row-list) variants against the numpy ones."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from coiler.core import geometry as g


def _rotations(n: int = 200, seed: int = 0) -> list[Rotation]:
    """Random rotations, plus the awkward ones: identity, half turns about each axis and a diagonal, near-π, tiny."""
    rng = np.random.default_rng(seed)
    out = list(Rotation.random(n, random_state=seed))
    out += [Rotation.identity()]
    out += [Rotation.from_rotvec(math.pi * np.asarray(a, float) / np.linalg.norm(a)) for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1])]
    out += [Rotation.from_rotvec((math.pi - 1e-7) * a / np.linalg.norm(a)) for a in rng.normal(size=(5, 3))]
    out += [Rotation.from_rotvec(1e-10 * a) for a in rng.normal(size=(5, 3))]
    return out


def _same_rotation_quat(q, ref):
    """Quaternions q and -q are the same rotation."""
    q, ref = np.asarray(q, float), np.asarray(ref, float)
    assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-9, (q, ref)


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(1)
    for _ in range(20):
        v, w = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(g.skew(v) @ w, np.cross(v, w), atol=1e-14)
        np.testing.assert_array_equal(g.skew(v), -g.skew(v).T)


def test_rotvec_matrix_and_rotation_log_match_scipy_and_invert_each_other():
    for r in _rotations():
        rv, R = r.as_rotvec(), r.as_matrix()
        np.testing.assert_allclose(g.rotvec_matrix(rv), R, atol=1e-12)
        log = g.rotation_log(R)
        near_pi = np.linalg.norm(rv) > math.pi - 1e-6  # there the axis comes from R's symmetric part: ~1e-7 accurate
        np.testing.assert_allclose(g.rotvec_matrix(log), R, atol=1e-6 if near_pi else 1e-12)  # the round trip
        assert np.linalg.norm(log) == pytest.approx(np.linalg.norm(rv), abs=1e-7)
        if np.linalg.norm(rv) < math.pi - 1e-3:  # away from π the rotation vector is unique
            np.testing.assert_allclose(log, rv, atol=1e-9)


def test_known_rotations():
    np.testing.assert_allclose(g.rotvec_matrix([0.0, 0.0, math.pi / 2]) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(g.rotvec_matrix([math.pi / 2, 0.0, 0.0]) @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_array_equal(g.rotvec_matrix([0.0, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(g.rotation_log(np.diag([1.0, -1.0, -1.0])), [math.pi, 0.0, 0.0], atol=1e-9)  # half turn about x
    R_des = g.rotvec_matrix([0.0, 0.3, 0.0])
    R = g.rotvec_matrix([0.0, 0.0, 0.2])
    np.testing.assert_allclose(g.rotvec_matrix(g.rotation_error(R, R_des)) @ R, R_des, atol=1e-12)
    assert g.rotation_angle_deg(np.eye(3), g.rotvec_matrix([0.0, 0.0, math.radians(30)])) == pytest.approx(30.0, abs=1e-9)
    assert g.quat_angle([0, 0, 0, 1], Rotation.from_rotvec([0.2, 0.0, 0.0]).as_quat()) == pytest.approx(0.2, abs=1e-14)
    assert g.quat_angle([0, 0, 0, 1], [0, 0, 0, -1]) == 0.0  # q and -q: the same rotation


def test_quaternions_match_scipy_both_ways():
    for r in _rotations():
        q_ref, R = r.as_quat(), r.as_matrix()
        np.testing.assert_allclose(g.quat_matrix(q_ref), R, atol=1e-12)
        q = g.matrix_quat(R)
        _same_rotation_quat(q, q_ref)
        assert q[3] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-12
        rows = [[float(v) for v in R[i]] + [0.1 * i] for i in range(3)]  # a 3×4 row-list transform of floats
        q_rows = g.rows_quat(rows)
        assert all(type(v) is float for v in q_rows)
        _same_rotation_quat(q_rows, q_ref)
    qs = np.stack([r.as_quat() for r in _rotations(20)])
    np.testing.assert_allclose(g.quat_matrix(qs), Rotation.from_quat(qs).as_matrix(), atol=1e-12)  # batched


def test_quat_angle_matches_scipy():
    rs = _rotations(50)
    for a, b in zip(rs, rs[1:]):
        assert g.quat_angle(a.as_quat(), b.as_quat()) == pytest.approx((a.inv() * b).magnitude(), abs=1e-9)
        assert g.rotation_angle_deg(a.as_matrix(), b.as_matrix()) == pytest.approx(math.degrees((a.inv() * b).magnitude()), abs=1e-5)


def test_yaw_quat_and_yaw_of():
    yaws = np.linspace(-3.0, 3.0, 13)
    np.testing.assert_allclose(g.yaw_quat(yaws), Rotation.from_euler("z", yaws[:, None]).as_quat(), atol=1e-15)
    assert g.yaw_quat(0.4).shape == (4,)
    for yaw in yaws:
        R = Rotation.from_euler("z", yaw).as_matrix()
        assert g.yaw_of(R) == pytest.approx(yaw, abs=1e-14)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("ZYX", [yaw, 0.2, -0.1]).as_matrix()  # tilted: the heading of its x axis
        assert g.yaw_of(T) == pytest.approx(yaw, abs=1e-14)


def test_min_rotation_takes_a_to_b_without_twist():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        R = g.min_rotation(a, b)
        np.testing.assert_allclose(R @ a, b, atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        angle = Rotation.from_matrix(R).magnitude()
        assert angle == pytest.approx(math.acos(np.clip(a @ b, -1.0, 1.0)), abs=1e-9)  # the smallest: the angle between
        np.testing.assert_allclose(R @ np.cross(a, b), np.cross(a, b), atol=1e-12)  # about a × b (no twist)
    assert g.min_rotation(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])) is None


def test_frames():
    for z in ([0.0, 0.0, 1.0], [0.3, -0.2, 0.9], [1.0, 0.0, 0.0], [0.0, 0.0, -2.0]):
        R = g.frame_with_z(np.array(z))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], np.array(z) / np.linalg.norm(z), atol=1e-12)
    R = g.frame_with_z(np.array([0.3, -0.2, 0.9]))
    assert abs(R[2, 0]) < 1e-12  # x horizontal
    R = g.look_at_rotation([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0])  # looking straight down, image-up = +y
    np.testing.assert_allclose(R, [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], atol=1e-15)
    with pytest.raises(ValueError, match="parallel"):
        g.look_at_rotation([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0])

"""3D keypoints on the two-arm rig: its camera set, calibration in the rig (poses and intrinsics recovered, cached), the
calibrated multi-view sensor against the rig's truth in seeded moving states, and bad input."""

import json

import numpy as np
import pytest

from coiler.core.errors import ConfigError
from coiler.core.interfaces import KeypointSensor
from coiler.core.types import SensorStatus
from coiler.dual_perception import check_camera_set, gripper_positions_m, make_dual_sensor
from coiler.dual_rig_motion import RigMotion, arm_servo_command
from coiler.rig_calibration import calibrate_dual_rig, dual_calibration_cache_path, ensure_dual_calibration, pose_error
from perception.camera_model import CameraPose, Intrinsics, PinholeCamera
from perception.multiview_config import load_multiview_config
from sim_rig.camera import CameraSetConfig, load_camera_set
from sim_rig.dual import DualArmRig

RED_MIN = 5  # red pixels: a rendered bead has 10-50


@pytest.fixture(scope="module")
def rig():
    r = DualArmRig.from_names("fiber_0p6")
    r.reset(0)
    yield r
    r.close()


@pytest.fixture(scope="module")
def calibration(rig):
    return calibrate_dual_rig(rig, load_multiview_config())


def _red(rgb):
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(((r > 150) & (g < 60) & (b < 60)).sum())


def test_rig_renders_its_camera_set_overhead_first_as_capture(rig):
    assert rig.camera_names == tuple(load_camera_set().cameras)
    views = rig.capture_views()
    assert len(views) == len(rig.camera_names) == 2
    for frame, cam in zip(views, rig.camera_set.cameras.values()):
        assert frame.rgb.shape == (cam.height_px, cam.width_px, 3) and frame.depth_m.shape == (cam.height_px, cam.width_px)
        assert _red(frame.rgb) > RED_MIN * rig.fiber_config.n_markers  # the beads are in every view
    assert np.array_equal(rig.capture().rgb, views[rig.camera_names.index("overhead")].rgb)


def test_cleared_table_hides_fiber_and_arms_and_restores_them(rig):
    before = [f.rgb.copy() for f in rig.capture_views()]
    with rig.cleared_table():
        cleared = rig.capture_views()
        assert all(_red(f.rgb) == 0 for f in cleared)
        # the arms are gone too: the overhead view is the bare table colour wherever the arms stood
        assert np.count_nonzero(np.any(cleared[0].rgb != cleared[0].rgb[0, 0], axis=2)) < 50
    assert all(np.array_equal(a, f.rgb) for a, f in zip(before, rig.capture_views()))


def test_calibration_in_the_rig_recovers_every_camera(rig, calibration):
    """Measured (seed 0): centre 1.6 / 1.0 mm, rotation 0.08 / 0.05 deg, focal lengths <= 0.9 px off, points of the work
    volume reprojected <= 0.35 px from where the rendered cameras put them; the tolerances are about 1.5x that."""
    results, images = calibration
    assert [len(i) for i in images] == [len(load_multiview_config().calibration.placements)] * 2
    grid = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 5), np.linspace(0.15, 0.45, 3), np.linspace(0.1, 0.5, 3)), -1).reshape(-1, 3)
    for result, cam in zip(results, rig.camera_set.cameras.values()):
        centre_mm, angle_deg = pose_error(result, cam)
        assert centre_mm < 2.5 and angle_deg < 0.15, (centre_mm, angle_deg)
        k = result.intrinsics
        assert abs(k.fx_px - cam.fx_px) < 1.5 and abs(k.fy_px - cam.fy_px) < 1.5
        assert abs(k.cx_px - cam.cx_px) < 2.0 and abs(k.cy_px - cam.cy_px) < 2.0
        rendered = PinholeCamera(Intrinsics.from_camera_config(cam), CameraPose.from_look_at(cam.position_m, cam.look_at_m, cam.up))
        shift = np.linalg.norm(PinholeCamera(k, result.pose).project(grid) - rendered.project(grid), axis=1)
        assert shift.max() < 0.6, shift.max()


def test_calibration_with_the_config_intrinsics_solves_the_pose_alone(rig):
    cfg = load_multiview_config()
    cfg = cfg.model_copy(update={"calibration": cfg.calibration.model_copy(update={"intrinsics": "config"})})
    results, _ = calibrate_dual_rig(rig, cfg)
    for result, cam in zip(results, rig.camera_set.cameras.values()):
        assert result.intrinsics.fx_px == cam.fx_px
        assert pose_error(result, cam)[0] < 2.0


def test_calibration_is_cached_per_camera_and_keyed_by_its_config(rig, tmp_path):
    cfg = load_multiview_config()
    first = ensure_dual_calibration(rig, cfg, tmp_path)
    paths = [dual_calibration_cache_path(c, cfg, tmp_path) for c in rig.camera_set.cameras.values()]
    assert all(p.is_file() for p in paths) and len(set(paths)) == 2
    again = ensure_dual_calibration(rig, cfg, tmp_path)
    for a, b in zip(first, again):
        np.testing.assert_allclose(a.pose.rotation_tc, b.pose.rotation_tc)
        assert a.intrinsics.fx_px == pytest.approx(b.intrinsics.fx_px)
    moved = rig.camera_set.cameras["oblique"].model_copy(update={"position_m": (0.0, -0.40, 0.75)})
    assert dual_calibration_cache_path(moved, cfg, tmp_path) != paths[1]


def _move(rig, motion, seconds, t0):
    dt = 1.0 / rig.robots.arms[0].servo_hz
    for k in range(int(round(seconds / dt))):
        cmds = [arm_servo_command(arm, s.positions_rad, tp, tr, dt)
                for arm, s, (tp, tr) in zip(rig.arms, rig.joint_states(), motion.targets(t0 + k * dt))]
        assert rig.command_arms(cmds)
        rig.advance(dt)
    return t0 + seconds


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_sensor_on_the_rig_follows_the_moving_fiber_in_order(rig, seed, tmp_path):
    rig.reset(seed)
    sensor = make_dual_sensor(rig, cache_root=tmp_path)
    assert isinstance(sensor, KeypointSensor)
    tcp = [arm.tcp_transform() for arm in rig.arms]
    motion = RigMotion(np.random.default_rng(seed), [t[:3, 3] for t in tcp], [t[:3, :3] for t in tcp], rig.fiber_config.length_m)
    t, errors, out_of_plane_m = 0.0, [], 0.0
    for k in range(25):  # 2.5 s: out of plane, twisted, spans changing
        t = _move(rig, motion, 0.1, t)
        kp = sensor.step(rig.capture_views(), gripper_positions_m(rig))
        truth = rig.truth().keypoints_m
        assert kp.status != SensorStatus.LOST, sensor.last_reason
        assert kp.positions_m.shape == (13, 3) and kp.confidence.shape == (13,)
        nearest = np.argmin(np.linalg.norm(kp.positions_m[:, None] - truth[None], axis=2), axis=1)
        assert nearest.tolist() == list(range(13)), (k, nearest)  # ordered from arm 0's gripper to arm 1's
        errors.append(np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3)
        out_of_plane_m = max(out_of_plane_m, float(np.ptp(truth[:, 1])))
    errors = np.concatenate(errors)
    assert out_of_plane_m > 0.01  # the fiber left its vertical plane
    assert np.median(errors) < 1.5 and errors.max() < 8.0, (np.median(errors), errors.max())


def test_gripper_positions_come_from_the_kinematics(rig):
    g = gripper_positions_m(rig)
    assert g.shape == (2, 3)
    np.testing.assert_allclose(g, [p.position_m for p in rig.tcp_poses()], atol=1e-9)


def test_bad_input_one_line(rig, tmp_path):
    sensor = make_dual_sensor(rig, cache_root=tmp_path)
    views = rig.capture_views()
    kp = sensor.step(views[:1], gripper_positions_m(rig))  # wrong number of frames: lost, one-line reason (never raises)
    assert kp.status == SensorStatus.LOST and "1 frames for 2 calibrated views" in sensor.last_reason and "\n" not in sensor.last_reason
    swapped = CameraSetConfig(cameras=dict(reversed(list(rig.camera_set.cameras.items()))))
    with pytest.raises(ConfigError, match="does not match the rig") as err:
        check_camera_set(rig, swapped)
    assert "\n" not in str(err.value)
    other = rig.camera_set.model_copy(update={"cameras": {**rig.camera_set.cameras,
                                                         "oblique": rig.camera_set.cameras["oblique"].model_copy(update={"fx_px": 500.0})}})
    with pytest.raises(ConfigError, match="oblique"):
        make_dual_sensor(rig, cameras=other, cache_root=tmp_path)


def test_one_camera_rig_cannot_make_a_3d_sensor(tmp_path):
    with DualArmRig.from_names("fiber_0p6", camera_config=load_camera_set().cameras["overhead"]) as one:
        assert one.camera_names == ("overhead",)
        with pytest.raises(ConfigError, match="at least 2"):
            make_dual_sensor(one, cache_root=tmp_path)


def test_calibrate_and_bench_commands_on_the_dual_cell(capsys, tmp_path, monkeypatch):
    from coiler.cli import main

    monkeypatch.setenv("COILER_CACHE", str(tmp_path))
    assert main(["calibrate", "--cell", "dual", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["cameras"] == ["overhead", "oblique"]
    assert out["oblique_sim_centre_error_mm"] < 2.5 and out["overhead_reprojection_rms_px"] < 0.5
    assert main(["calibrate", "--cell", "dual", "--out", str(tmp_path / "x.json")]) == 2
    assert main(["bench", "perception", "--cell", "dual", "--frames", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["scene"] == "rig" and out["frames"] == 3 and out["ordering_errors"] == 0
    for key in ("median_error_mm", "p95_error_mm", "ms_per_frame_median", "per_marker_median_error_mm"):
        assert key in out


def _box_on_ray(rig, camera_index, targets_m, fraction=0.6, half_m=0.03):
    """A grey visual box on the rays from one camera to the targets (at ``fraction`` of the way): hides them there only."""
    import pybullet as p

    centre = np.asarray(rig.cameras[camera_index].config.position_m)
    at = centre + fraction * (np.mean(targets_m, axis=0) - centre)
    vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[half_m] * 3, rgbaColor=[0.6, 0.62, 0.66, 1.0], physicsClientId=rig.client)
    return p.createMultiBody(0, -1, vs, list(at), physicsClientId=rig.client)


def test_sensor_on_the_rig_tracks_through_occlusion_of_one_and_both_views(rig, tmp_path):
    """Markers 5-7 hidden from the overhead camera (one view: on the oblique ray, lower confidence), then from both
    (filled in between their neighbours, confidence 0), while the arms move; then seen again. Ordering always right."""
    import pybullet as p

    rig.reset(4)
    sensor = make_dual_sensor(rig, cache_root=tmp_path)
    tcp = [arm.tcp_transform() for arm in rig.arms]
    motion = RigMotion(np.random.default_rng(4), [t[:3, 3] for t in tcp], [t[:3, :3] for t in tcp], rig.fiber_config.length_m)
    t = 0.0
    for _ in range(5):
        t = _move(rig, motion, 0.1, t)
        kp = sensor.step(rig.capture_views(), gripper_positions_m(rig))
    hidden = [5, 6, 7]
    boxes = [_box_on_ray(rig, 0, rig.truth().keypoints_m[hidden])]
    phases = []
    try:
        for phase in ("one view", "both views"):
            if phase == "both views":
                boxes.append(_box_on_ray(rig, 1, rig.truth().keypoints_m[hidden], fraction=0.5))
            for _ in range(4):
                t = _move(rig, motion, 0.05, t)
                kp = sensor.step(rig.capture_views(), gripper_positions_m(rig))
                truth = rig.truth().keypoints_m
                nearest = np.argmin(np.linalg.norm(kp.positions_m[:, None] - truth[None], axis=2), axis=1)
                assert nearest.tolist() == list(range(13)), (phase, nearest)
                err = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
                phases.append((phase, sensor.last_views_seen[hidden].copy(), kp.confidence[hidden].copy(), err[hidden].max()))
    finally:
        for b in boxes:
            p.removeBody(b, physicsClientId=rig.client)
    one = [x for x in phases if x[0] == "one view"]
    both = [x for x in phases if x[0] == "both views"]
    assert any((v == 1).sum() >= 2 for _, v, _, _ in one), one  # the overhead camera did lose them: one view each
    assert all((c[v == 1] < 1.0).all() for _, v, c, _ in one)  # with a lower confidence
    assert any((v == 0).sum() >= 2 for _, v, _, _ in both), both  # hidden in every view: filled in
    assert all((c[v == 0] == 0.0).all() for _, v, c, _ in both)  # with confidence 0
    assert max(e for *_, e in phases) < 10.0, phases  # filled in / one-view markers stay near the truth
    t = _move(rig, motion, 0.1, t)
    kp = sensor.step(rig.capture_views(), gripper_positions_m(rig))
    assert (sensor.last_views_seen[hidden] == 2).all()  # seen again, by both cameras


def test_end_markers_at_the_grippers_when_configured(rig, tmp_path):
    cfg = load_multiview_config()
    cfg = cfg.model_copy(update={"tracking": cfg.tracking.model_copy(update={"end_markers": "gripper"})})
    rig.reset(5)
    sensor = make_dual_sensor(rig, perception=cfg, cache_root=tmp_path)
    tcp = [arm.tcp_transform() for arm in rig.arms]
    motion = RigMotion(np.random.default_rng(5), [t[:3, 3] for t in tcp], [t[:3, :3] for t in tcp], rig.fiber_config.length_m)
    t = 0.0
    for _ in range(8):
        t = _move(rig, motion, 0.1, t)
        g = gripper_positions_m(rig)
        kp = sensor.step(rig.capture_views(), g)
        np.testing.assert_allclose(kp.positions_m[[0, -1]], g)
        assert kp.confidence[0] == kp.confidence[-1] == 1.0
        # the rig's clamps hold the end beads at the TCPs: within the clamp error
        assert np.linalg.norm(kp.positions_m[[0, -1]] - rig.truth().keypoints_m[[0, -1]], axis=1).max() < 2e-3

"""The rig camera: rendered images obey the configured pinhole intrinsics (OpenCV convention) and give metric depth."""

import numpy as np
import pybullet as p
import pytest
from scipy import ndimage

from coiler.core.config import config_root, load
from coiler.core.schemas import CameraConfig
from sim_rig.camera import SimCamera, kinect_v2_intrinsics

CAM = load(CameraConfig, config_root() / "camera.yaml")


@pytest.fixture()
def client():
    c = p.connect(p.DIRECT)
    yield c
    p.disconnect(c)


def _sphere(client, centre, radius=0.008, rgba=(1, 0, 0, 1)):
    vs = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba), physicsClientId=client)
    return p.createMultiBody(0, -1, vs, list(centre), physicsClientId=client)


def _pinhole(points, cam):
    """Independent pinhole projection: look-at pose (OpenCV axes) + K."""
    c = np.asarray(cam.position_m, float)
    z = np.asarray(cam.look_at_m, float) - c
    z /= np.linalg.norm(z)
    y = -(np.asarray(cam.up, float) - np.dot(cam.up, z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    pc = (np.asarray(points, float) - c) @ np.stack([x, y, z]).T
    return np.column_stack([cam.fx_px * pc[:, 0] / pc[:, 2] + cam.cx_px, cam.fy_px * pc[:, 1] / pc[:, 2] + cam.cy_px]), pc[:, 2]


def test_shipped_intrinsics_are_the_scaled_kinect_v2():
    k = kinect_v2_intrinsics(CAM.width_px, CAM.height_px)
    assert (CAM.width_px, CAM.height_px) == (640, 480)
    assert CAM.fx_px == pytest.approx(k["fx_px"], abs=1e-3) and CAM.fy_px == pytest.approx(k["fy_px"], abs=1e-3)
    assert CAM.cx_px == pytest.approx(k["cx_px"]) and CAM.cy_px == pytest.approx(k["cy_px"])
    assert k["fx_px"] == pytest.approx(1081.37 * 480 / 1080) and k["cx_px"] == pytest.approx(319.5)
    # at the native size the scaling is the identity
    assert kinect_v2_intrinsics(1920, 1080) == pytest.approx({"fx_px": 1081.37, "fy_px": 1081.37, "cx_px": 959.5, "cy_px": 539.5})


def test_view_matrix_is_glu_look_at(client):
    cam = SimCamera(client, CAM)
    ref = p.computeViewMatrix(CAM.position_m, CAM.look_at_m, CAM.up, physicsClientId=client)
    assert np.allclose(cam.view_matrix, ref, atol=1e-6)


def test_rendered_blobs_sit_where_the_intrinsics_project_them(client):
    centres = np.array([[x, y, (0.0, 0.1, 0.25)[k % 3]] for k, (x, y) in enumerate(
        [(x, y) for x in (-0.45, -0.15, 0.15, 0.45) for y in (-0.05, 0.3, 0.6)])])
    for c in centres:
        _sphere(client, c)
    frame = SimCamera(client, CAM).render(0.0)
    red = (frame.rgb[:, :, 0] > 120) & (frame.rgb[:, :, 1] < 60) & (frame.rgb[:, :, 2] < 60)
    labels, n = ndimage.label(red)
    assert n == len(centres)
    blobs = np.array(ndimage.center_of_mass(red, labels, range(1, n + 1)))[:, ::-1]  # (u, v) in pixel-index units
    uv, _ = _pinhole(centres, CAM)
    errors = [np.min(np.linalg.norm(blobs - q, axis=1)) for q in uv]
    assert max(errors) < 0.3, f"blob centroid vs pinhole projection: max {max(errors):.3f} px"


def test_depth_is_metric_for_rendered_and_background_pixels(client):
    # a flat box top at 0.12 m and the (unrendered) table at z = 0, both compared with the ray-plane distance
    half = [0.1, 0.08, 0.01]
    vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.2, 0.8, 0.2, 1], physicsClientId=client)
    p.createMultiBody(0, -1, vs, [0.2, 0.3, 0.11], physicsClientId=client)
    frame = SimCamera(client, CAM).render(0.0)
    for point, rendered in (([0.2, 0.31, 0.12], True), ([-0.3, 0.5, 0.0], False), ([0.5, 0.0, 0.0], False)):
        uv, z = _pinhole([point], CAM)
        u, v = np.round(uv[0]).astype(int)
        # the pixel centre's own ray hits the plane at a slightly different point: re-intersect for that pixel
        c = np.asarray(CAM.position_m, float)
        zc = np.asarray(CAM.look_at_m, float) - c
        zc /= np.linalg.norm(zc)
        yc = -(np.asarray(CAM.up, float) - np.dot(CAM.up, zc) * zc)
        yc /= np.linalg.norm(yc)
        xc = np.cross(yc, zc)
        ray = xc * (u - CAM.cx_px) / CAM.fx_px + yc * (v - CAM.cy_px) / CAM.fy_px + zc  # camera-z component = 1
        expected = (point[2] - c[2]) / ray[2]
        assert frame.depth_m[v, u] == pytest.approx(expected, abs=1e-3), (point, rendered)
    assert frame.depth_m.dtype == np.float32 and frame.rgb.dtype == np.uint8 and frame.rgb.shape == (480, 640, 3)


def test_background_is_the_table_colour(client):
    frame = SimCamera(client, CAM, background_rgb=(10, 20, 30)).render(1.5)
    assert frame.timestamp_s == 1.5
    assert np.all(frame.rgb[240, 320] == (10, 20, 30))


def test_camera_sees_the_0p6_fiber_workspace():
    """Every point of the half-disk y >= 0 within 0.6 m of the clip (table origin) projects into the image."""
    from coiler.core.geometry import look_at_rotation

    rot = look_at_rotation(CAM.position_m, CAM.look_at_m, CAM.up)
    ang = np.linspace(0.0, np.pi, 37)
    rim = np.column_stack([0.6 * np.cos(ang), 0.6 * np.sin(ang), np.zeros_like(ang)])
    pts = np.vstack([rim, [[0.0, 0.0, 0.0]]])
    pc = (pts - np.asarray(CAM.position_m)) @ rot.T
    u = CAM.fx_px * pc[:, 0] / pc[:, 2] + CAM.cx_px
    v = CAM.fy_px * pc[:, 1] / pc[:, 2] + CAM.cy_px
    assert np.all((u >= 0) & (u <= CAM.width_px - 1) & (v >= 0) & (v <= CAM.height_px - 1))


def test_bad_camera_config_is_one_line_error(tmp_path):
    from coiler.core.errors import ConfigError
    from sim_rig.rig import load_camera_config

    path = tmp_path / "camera.yaml"
    body = (config_root() / "camera.yaml").read_text().replace("cx_px: 319.5", "cx_px: 900.0")
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load_camera_config(path)
    assert str(path) in str(info.value) and "principal point" in str(info.value) and "\n" not in str(info.value)

"""Triangulation of marker centres from several calibrated views: DLT, Gauss–Newton refinement, reprojection error.

Vectorised over markers: `uv_px` is (V, N, 2) measured pixel coordinates (NaN where view v did not see marker n).
The DLT is solved in normalised image coordinates (K⁻¹·uv, well conditioned) and the refinement minimises the
summed squared *pixel* reprojection error, the quantity the acceptance check reads.
"""

from __future__ import annotations

import numpy as np

from perception.camera_model import PinholeCamera


def _normalised(cam: PinholeCamera, uv_px: np.ndarray) -> np.ndarray:
    """Measured pixels (N, 2) → normalised image coordinates (N, 2) (x/z, y/z in the camera frame)."""
    k = cam.intrinsics
    uv = k.correct(uv_px)
    return np.column_stack([(uv[:, 0] - k.cx_px) / k.fx_px, (uv[:, 1] - k.cy_px) / k.fy_px])


def triangulate_dlt(cams: list[PinholeCamera], uv_px: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation: (N, 3) table-frame points from (V, N, 2) pixels; NaN where < 2 views see a marker."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    v_count, n = uv_px.shape[:2]
    a = np.zeros((n, 2 * v_count, 4))
    seen = np.all(np.isfinite(uv_px), axis=2)  # (V, N)
    for v, cam in enumerate(cams):
        p = np.hstack([cam.pose.rotation_tc, cam.pose.translation_tc_m[:, None]])  # normalised camera [R | t]
        xy = np.zeros((n, 2))
        if seen[v].any():
            xy[seen[v]] = _normalised(cam, uv_px[v, seen[v]])
        rows_u = xy[:, 0:1] * p[2] - p[0]
        rows_v = xy[:, 1:2] * p[2] - p[1]
        a[:, 2 * v] = np.where(seen[v][:, None], rows_u, 0.0)
        a[:, 2 * v + 1] = np.where(seen[v][:, None], rows_v, 0.0)
    out = np.full((n, 3), np.nan)
    ok = seen.sum(axis=0) >= 2
    if ok.any():
        _, _, vt = np.linalg.svd(a[ok])
        h = vt[:, -1, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            out[ok] = h[:, :3] / h[:, 3:4]
    return out


def reprojection_errors(cams: list[PinholeCamera], points_m: np.ndarray, uv_px: np.ndarray) -> np.ndarray:
    """(V, N) pixel distance between each view's detection and the projection of points_m (N, 3); NaN where unseen."""
    return np.stack([np.linalg.norm(cam.project(points_m) - uv_px[v], axis=1) for v, cam in enumerate(cams)])


def refine(cams: list[PinholeCamera], points_m: np.ndarray, uv_px: np.ndarray, iterations: int) -> np.ndarray:
    """Gauss–Newton on the summed squared pixel reprojection error of every marker seen in ≥ 2 views; (N, 3)."""
    x = np.array(points_m, dtype=np.float64)
    seen = np.all(np.isfinite(uv_px), axis=2)
    ok = (seen.sum(axis=0) >= 2) & np.all(np.isfinite(x), axis=1)
    if not ok.any():
        return x
    xo = x[ok]
    for _ in range(iterations):
        h = np.zeros((len(xo), 3, 3))
        g = np.zeros((len(xo), 3))
        for v, cam in enumerate(cams):
            m = seen[v, ok]
            r_tc, t = cam.pose.rotation_tc, cam.pose.translation_tc_m
            pc = xo @ r_tc.T + t
            z = pc[:, 2]
            k = cam.intrinsics
            u = k.fx_px * pc[:, 0] / z + k.cx_px - k.pixel_offset_px[0]
            w = k.fy_px * pc[:, 1] / z + k.cy_px - k.pixel_offset_px[1]
            obs = np.where(m[:, None], uv_px[v, ok], 0.0)
            res = np.column_stack([u, w]) - obs  # (n, 2)
            jc = np.zeros((len(xo), 2, 3))
            jc[:, 0, 0] = k.fx_px / z
            jc[:, 0, 2] = -k.fx_px * pc[:, 0] / z**2
            jc[:, 1, 1] = k.fy_px / z
            jc[:, 1, 2] = -k.fy_px * pc[:, 1] / z**2
            j = jc @ r_tc  # (n, 2, 3)
            j = np.where(m[:, None, None], j, 0.0)
            res = np.where(m[:, None], res, 0.0)
            h += np.einsum("nki,nkj->nij", j, j)
            g += np.einsum("nki,nk->ni", j, res)
        try:
            xo = xo - np.linalg.solve(h + 1e-12 * np.eye(3), g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            break
    x[ok] = xo
    return x


def ray_angle_deg(cams: list[PinholeCamera], points_m: np.ndarray, a: int = 0, b: int = 1) -> np.ndarray:
    """(N,) angle (deg) between the rays from cameras a and b to each point: small = little depth information."""
    da = points_m - cams[a].centre_m
    db = points_m - cams[b].centre_m
    cos = np.sum(da * db, axis=1) / (np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def closest_on_ray(cam: PinholeCamera, uv_px: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """(N, 3) the point on each pixel's ray (N, 2) nearest to points_m (N, 3), in front of the camera."""
    d = cam.rays(uv_px)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    s = np.maximum(np.sum((points_m - cam.centre_m) * d, axis=1), 1e-3)
    return cam.centre_m + s[:, None] * d

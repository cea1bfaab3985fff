"""Marker detection: HSV colour segmentation, connected components, sub-pixel centroids.

The beads are small (a few pixels across at ~2 mm/px), so a binary-mask centroid (the first image moments of
the component) is the estimator: its quantisation error is ~0.1–0.2 px for a 3–4 px disc. A blob much
larger than one bead (two beads touching where the fiber crosses itself) is split by a deterministic
2-means along its principal axis. A bead partly hidden by the arm is kept with a reduced weight, since its
centroid is biased toward the visible part (up to 4r/3π ≈ 1.7 mm for half a bead): it is recognised by a
small area or, with a depth image, by something markedly nearer the camera right next to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.config import DetectionConfig


@dataclass(frozen=True)
class Detections:
    """Blobs found in one image.

    uv_px: (M, 2) measured centroids (index space, column then row); area_px: (M,) pixel counts (a split blob
    reports its share); weight: (M,) in (0, 1], 1 for a full bead; depth_m: (M,) nearest depth inside each
    blob (camera z, metres) or NaN without a depth image.
    """

    uv_px: np.ndarray
    area_px: np.ndarray
    weight: np.ndarray
    depth_m: np.ndarray

    @classmethod
    def empty(cls) -> Detections:
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))

    def __len__(self) -> int:
        return len(self.uv_px)


def pixel_box(uv: np.ndarray, margin_px: float, shape: tuple[int, ...]) -> tuple[int, int, int, int] | None:
    """The region of interest (x0, y0, x1, y1) around projected points ``uv`` (K, 2) px, widened by ``margin_px`` and
    clipped to an image of ``shape`` (H, W, ...); None when less than 2 px remain in either direction."""
    h, w = shape[:2]
    x0, y0 = np.floor(uv.min(axis=0) - margin_px).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0) + margin_px).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return int(x0), int(y0), int(x1), int(y1)


def _split_blob(ys: np.ndarray, xs: np.ndarray, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split a blob's pixel coordinates into k groups along its principal axis (deterministic Lloyd iterations)."""
    pts = np.column_stack([xs, ys]).astype(np.float64)
    mean = pts.mean(axis=0)
    cov = np.cov((pts - mean).T) if len(pts) > 2 else np.eye(2)
    axis = np.linalg.eigh(cov)[1][:, -1]
    proj = (pts - mean) @ axis
    centres = np.quantile(proj, (np.arange(k) + 0.5) / k)
    for _ in range(8):
        label = np.argmin(np.abs(proj[:, None] - centres[None, :]), axis=1)
        new = np.array([proj[label == j].mean() if np.any(label == j) else centres[j] for j in range(k)])
        if np.allclose(new, centres):
            break
        centres = new
    label = np.argmin(np.abs(proj[:, None] - centres[None, :]), axis=1)
    return [(pts[label == j, 0], pts[label == j, 1]) for j in range(k) if np.any(label == j)]


class MarkerDetector:
    """Finds marker beads of the configured colour in an RGB image.

    expected_area_px: the pixel area of one fully visible bead (from the bead size and the camera distance);
    it sets the partial / merged thresholds.
    """

    def __init__(self, cfg: DetectionConfig, expected_area_px: float) -> None:
        self.cfg = cfg
        self.expected_area_px = max(float(expected_area_px), 1.0)
        self._lows = [np.array([r.hue_min, r.sat_min, r.val_min], np.uint8) for r in cfg.colour_ranges]
        self._highs = [np.array([r.hue_max, 255, 255], np.uint8) for r in cfg.colour_ranges]

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W) uint8 mask (255 = marker colour) of an (H, W, 3) uint8 RGB image."""
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        out = cv2.inRange(hsv, self._lows[0], self._highs[0])
        for lo, hi in zip(self._lows[1:], self._highs[1:]):
            out |= cv2.inRange(hsv, lo, hi)
        return out

    def detect(self, rgb: np.ndarray, depth_m: np.ndarray | None = None) -> Detections:
        """Blobs of an (H, W, 3) uint8 RGB image; depth_m (H, W) optional. Raises nothing for a valid array.

        Labels come from `cv2.connectedComponents` (8-connected) and the per-blob moments from the mask pixels
        (`cv2.findNonZero` + bincount): ~10× faster than `connectedComponentsWithStats` on a sparse mask.
        """
        mask = self.mask(rgb)
        nz = cv2.findNonZero(mask)
        if nz is None:
            return Detections.empty()
        n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
        xy = nz.reshape(-1, 2)
        xs, ys = xy[:, 0], xy[:, 1]
        lab = labels[ys, xs]
        area = np.bincount(lab, minlength=n).astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            cu = np.bincount(lab, weights=xs, minlength=n) / area
            cv = np.bincount(lab, weights=ys, minlength=n) / area
        has_depth = depth_m is not None and depth_m.shape == mask.shape
        cfg = self.cfg
        exp = self.expected_area_px
        # per-blob pixel groups: sort the mask pixels by label once; reduceat gives per-blob extrema
        order = np.argsort(lab, kind="stable")
        xs_s, ys_s, lab_s = xs[order], ys[order], lab[order]
        starts = np.searchsorted(lab_s, np.arange(n))
        if has_depth:
            d_s = depth_m[ys_s, xs_s]
            d_min_all = np.minimum.reduceat(d_s, starts[1:]) if n > 1 else np.zeros(0)
            x_lo, x_hi = np.minimum.reduceat(xs_s, starts[1:]), np.maximum.reduceat(xs_s, starts[1:])
            y_lo, y_hi = np.minimum.reduceat(ys_s, starts[1:]), np.maximum.reduceat(ys_s, starts[1:])
        h, w = mask.shape
        uv, areas, weight, depth = [], [], [], []
        for i in range(1, n):
            a = area[i]
            if a < cfg.min_area_px or a > cfg.max_area_px:
                continue
            k = int(round(a / exp)) if a > cfg.merge_area_fraction * exp else 1
            if k <= 1:
                parts = [(cu[i], cv[i], a)]
            else:
                sl = slice(starts[i], starts[i] + int(a))
                parts = [(px.mean(), py.mean(), float(len(px))) for px, py in _split_blob(ys_s[sl], xs_s[sl], k)]
            d_min = np.nan
            occluded = False
            if has_depth:
                j = i - 1
                d_min = float(d_min_all[j])
                # something nearer the camera right next to the bead (the arm) hides part of it: centroid biased
                r = 2
                x0, x1 = max(int(x_lo[j]) - r, 0), min(int(x_hi[j]) + r + 1, w)
                y0, y1 = max(int(y_lo[j]) - r, 0), min(int(y_hi[j]) + r + 1, h)
                occluded = bool(depth_m[y0:y1, x0:x1].min() < d_min - cfg.occluder_margin_m)
            for u, v, pa in parts:
                uv.append((u, v))
                areas.append(pa)
                wgt = min(1.0, pa / exp) if pa < cfg.partial_area_fraction * exp else 1.0
                weight.append(min(wgt, cfg.occluded_weight) if occluded else wgt)
                depth.append(d_min)
        if not uv:
            return Detections.empty()
        return Detections(np.asarray(uv, np.float64), np.asarray(areas, np.float64), np.asarray(weight), np.asarray(depth))

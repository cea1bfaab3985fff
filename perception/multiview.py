"""`MultiViewMarkerSensor`: frames of two (or more) calibrated colour cameras → the fiber's ordered 3D keypoints.

Implements `coiler.core.interfaces.KeypointSensor` with several views. Per tick:

1. detect the red beads in every view (`detection.MarkerDetector`; colour only — depth is not used), inside a
   region around the track's projected prediction when tracking;
2. identity per view: one optimal assignment (`linear_sum_assignment`) of the detections to the N markers'
   projected predictions, gated by each marker's 3D gate converted to pixels at its depth; a marker may stay
   unmatched at the cost of its gate (a spurious blob or a crossing bead is left out rather than swapped in);
3. markers matched in two views are triangulated (DLT, then Gauss–Newton on the pixel reprojection error); one whose
   refined point reprojects farther than `max_reprojection_error_px` in a view, or lies outside its 3D gate, is not
   a consistent pair: the view farther from the prediction is dropped. A marker seen in one view lies on that ray,
   at the point nearest its prediction (the track gives the depth), with `single_view_confidence`;
4. arc-length check in 3D: neighbours farther apart than s(1 + slack) cannot both be right — the worse match goes;
5. markers hidden in both views are filled in between their known neighbours (`tracking3d.ChainState.fill`), the
   ends anchored by the grippers' kinematic TCP positions; they carry confidence 0. With ``tracking.end_markers:
   gripper`` the two end markers are always placed at the grippers' TCPs (confidence 1): an end bead half inside its
   gripper gives a biased centroid (measured on the rig: 1.7-1.8 mm median error measured, 0.02-0.05 mm at the TCP).

Start-up (and after a lost track, and as the check of a track that does not triangulate every inner marker): every
pair of detections from views 0 and 1 consistent with the epipolar geometry (reprojection error ≤ the limit) is a
candidate 3D point, and the chain is ordered through them from gripper 0 to gripper 1 by one dynamic programme over the
whole chain (`tracking3d.order_globally`, ``tracking.ordering: global``): both grippers constrain it at once. With
``ordering: grown`` the chain is grown greedily from gripper 0 (`tracking3d.order_between_grippers`) and, grown from
gripper 1, must give the same ordering — on a looped fiber whose two end chains come close (measured on
`tune_dual_loop`) the two growths disagreed on 64 of 70 frames, each a ``lost`` frame. Status: ``ok`` — every marker triangulated from two views with full weight (an end hidden
under its gripper counts as anchored); ``degraded`` — some seen in one view, partly hidden or filled in; ``lost`` —
fewer than `min_visible` seen, more than `max_gap` consecutive filled in, or no ordering. `step` never raises.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from coiler.core.errors import ConfigError
from coiler.core.types import Frame, Keypoints, SensorStatus
from perception.calibration import CalibrationResult
from perception.camera_model import PinholeCamera
from perception.detection import Detections, MarkerDetector, pixel_box
from perception.multiview_config import MultiViewConfig
from perception.tracking3d import ChainState, order_between_grippers, order_globally
from perception.triangulation import closest_on_ray, ray_angle_deg, refine, reprojection_errors, triangulate_dlt

_BIG = 1.0e9


class MultiViewMarkerSensor:
    """3D keypoint sensor for the fiber held between two grippers, seen by V ≥ 2 calibrated cameras.

    cfg: settings; calibrations: one per view, in the order frames are passed to `step`; spacing_m: arc length between
    neighbouring markers (fiber length / (n_markers − 1)).
    """

    def __init__(self, cfg: MultiViewConfig, calibrations: Sequence[CalibrationResult], spacing_m: float) -> None:
        if len(calibrations) < 2:
            raise ConfigError(f"multi-view sensor: needs at least 2 calibrated views, got {len(calibrations)}")
        if not spacing_m > 0:
            raise ConfigError(f"multi-view sensor: spacing_m must be > 0 (fiber length / (n_markers - 1)), got {spacing_m}")
        self.cfg = cfg
        self.n = cfg.tracking.n_markers
        self.spacing_m = float(spacing_m)
        self.calibrations = list(calibrations)
        self.cams = [PinholeCamera(c.intrinsics, c.pose) for c in calibrations]
        self._shapes = [(c.intrinsics.height_px, c.intrinsics.width_px, 3) for c in calibrations]
        centre = np.asarray(cfg.work_centre_m, dtype=np.float64).reshape(1, 3)
        r = 0.5 * cfg.detection.marker_diameter_m
        self.detectors = []
        for cam in self.cams:
            z = float((centre @ cam.pose.rotation_tc.T + cam.pose.translation_tc_m)[0, 2])
            f = math.sqrt(cam.intrinsics.fx_px * cam.intrinsics.fy_px)
            self.detectors.append(MarkerDetector(cfg.detection, math.pi * (r * f / max(z, 1e-3)) ** 2))
        self.chain = ChainState(cfg.tracking, spacing_m)
        self.last_reason = ""
        self.last_views_seen = np.zeros(self.n, dtype=int)  # per marker: 2 = both views, 1 = one, 0 = none
        self.last_reprojection_px = np.full(self.n, np.nan)
        self.last_detections: list[Detections] = []
        self.last_view_matches = np.full((len(self.cams), self.n), -1)  # (V, N) detection index per view and marker, or -1
        self._matches = self.last_view_matches

    def reset(self) -> None:
        """Forget the track (a new trial)."""
        self.chain.reset()
        self.last_reason = ""
        self.last_views_seen = np.zeros(self.n, dtype=int)
        self.last_reprojection_px = np.full(self.n, np.nan)

    # ------------------------------------------------------------------ step
    def step(self, frames: Sequence[Frame], gripper_positions_m: np.ndarray | None = None) -> Keypoints:
        """Keypoints of one tick: positions_m (N, 3) table frame from gripper 0 to gripper 1, confidence (N,), status.

        frames: one per calibrated view, same order; gripper_positions_m: (2, 3) TCP positions of the grippers holding
        marker 0 and marker N−1 (joint state + forward kinematics); they anchor the ends and start the ordering.
        """
        ts = float("nan")
        try:
            ts = float(getattr(frames[0], "timestamp_s", float("nan")))
        except (TypeError, ValueError, IndexError, KeyError):
            pass
        try:
            if len(frames) != len(self.cams):
                return self._lost(f"{len(frames)} frames for {len(self.cams)} calibrated views", ts)
            anchors = self._anchors(gripper_positions_m)
            dets, problems = self._detect_all(frames)
            self.last_detections = dets
            if len(problems) == len(self.cams):
                return self._lost("; ".join(problems), ts)
            if self.chain.tracking:
                out = self._track(dets, anchors)
                if out is not None:
                    two = int((out[1] >= 2).sum())
                    if two < self.n - 2:  # not every inner marker triangulated: would ordering afresh explain more?
                        fresh = self._initialise(dets, anchors, commit=False)
                        if fresh is not None and int((fresh[1] >= 2).sum()) >= two + self.cfg.tracking.reorder_margin:
                            out = fresh
                    return self._finish(*out, anchors, ts, problems)
            out = self._initialise(dets, anchors)
            if out is None:
                return self._lost(f"cannot order the markers from gripper 0 ({[len(d) for d in dets]} blobs per view)", ts)
            return self._finish(*out, anchors, ts, problems)
        except Exception as err:  # noqa: BLE001 - the hot path reports, it never raises
            return self._lost(f"internal error: {type(err).__name__}: {err}", ts)

    # ------------------------------------------------------------------ detection
    def _anchors(self, grippers) -> np.ndarray | None:
        if grippers is None:
            return None
        g = np.asarray(grippers, dtype=np.float64)
        if g.shape != (2, 3) or not np.all(np.isfinite(g)):
            return None
        return g

    def _detect_all(self, frames: Sequence[Frame]) -> tuple[list[Detections], list[str]]:
        pred = self.chain.predicted() if self.chain.tracking else None
        dets, problems = [], []
        for v, frame in enumerate(frames):
            rgb = getattr(frame, "rgb", None)
            if not isinstance(rgb, np.ndarray) or rgb.shape != self._shapes[v] or rgb.dtype != np.uint8:
                problems.append(f"view {v}: no valid RGB image of shape {self._shapes[v]}")
                dets.append(Detections.empty())
                continue
            roi = self._roi(v, pred)
            if roi is None:
                dets.append(self.detectors[v].detect(rgb))
                continue
            x0, y0, x1, y1 = roi
            d = self.detectors[v].detect(rgb[y0:y1, x0:x1])
            dets.append(Detections(d.uv_px + (x0, y0), d.area_px, d.weight, d.depth_m) if len(d) else d)
        return dets, problems

    def _roi(self, v: int, pred: np.ndarray | None) -> tuple[int, int, int, int] | None:
        """Pixel box around the predicted markers, widened by the largest gate at the nearest depth; None = whole image."""
        if pred is None:
            return None
        cam = self.cams[v]
        z = (pred @ cam.pose.rotation_tc.T + cam.pose.translation_tc_m)[:, 2]
        if np.any(z <= 1e-3):
            return None
        uv = cam.project(pred)
        f = math.sqrt(cam.intrinsics.fx_px * cam.intrinsics.fy_px)
        m = (self.cfg.tracking.gate_max_m + self.cfg.detection.marker_diameter_m) * f / float(z.min()) * 1.5 + 3.0
        return pixel_box(uv, m, self._shapes[v])

    # ------------------------------------------------------------------ tracking
    def _assign_view(self, v: int, det: Detections, pred: np.ndarray, gates_m: np.ndarray) -> np.ndarray:
        """(N,) detection index per marker in view v, or −1: optimal assignment gated in pixels."""
        out = np.full(self.n, -1)
        if len(det) == 0:
            return out
        cam = self.cams[v]
        z = (pred @ cam.pose.rotation_tc.T + cam.pose.translation_tc_m)[:, 2]
        f = math.sqrt(cam.intrinsics.fx_px * cam.intrinsics.fy_px)
        gate_px = gates_m * f / np.maximum(z, 1e-3)
        d2 = np.sum((cam.project(pred)[:, None, :] - det.uv_px[None, :, :]) ** 2, axis=2)  # (N, M)
        cost = np.where(d2 <= gate_px[:, None] ** 2, d2, _BIG)
        dummy = np.full((self.n, self.n), _BIG)
        np.fill_diagonal(dummy, gate_px**2)
        rows, cols = linear_sum_assignment(np.hstack([cost, dummy]))
        for r, c in zip(rows, cols):
            if c < len(det) and cost[r, c] < _BIG:
                out[r] = c
        return out

    def _track(self, dets: list[Detections], anchors):
        pred = self.chain.predicted()
        gates = self.chain.gates_m()
        if anchors is not None:  # the ends are where the grippers hold them (kinematics): no drift, no widening gate
            pred[0], pred[-1] = anchors[0], anchors[1]
            gates[0] = gates[-1] = self.cfg.tracking.gate_m
        assign = np.stack([self._assign_view(v, d, pred, gates) for v, d in enumerate(dets)])  # (V, N)
        pos, views, conf, reproj = self._localise(dets, assign, pred, gates, anchors)
        if np.any(views[1:-1] < 2) and self._reacquire(dets, assign, pos, views, pred, anchors):
            pos, views, conf, reproj = self._localise(dets, assign, pred, gates, anchors)
        if int((views > 0).sum()) < self.cfg.tracking.min_visible:
            return None
        return pos, views, conf, reproj

    def _reacquire(self, dets, assign, pos, views, pred, anchors) -> bool:
        """Take back inner markers seen in < 2 views: a pair of otherwise unused detections of views 0 and 1 (or the
        marker's own detection and an unused one) that is epipolar-consistent and lies within the arc length of the
        marker's known neighbours. Nearest to the prediction wins. Updates `assign` in place; True if anything changed.

        This is how a marker is found again after it moved outside its gate while hidden, and how a one-view marker's
        depth (taken from the track) is replaced by a measurement as soon as the second view sees it again.
        """
        tri = self.cfg.triangulation
        limit = self.spacing_m * (1.0 + self.cfg.tracking.spacing_slack)
        known = views > 0
        ref = pos.copy()
        if anchors is not None:
            for k, g in ((0, anchors[0]), (self.n - 1, anchors[1])):
                if not known[k]:
                    ref[k], known[k] = g, True
        changed = False
        for k in range(1, self.n - 1):
            if views[k] >= 2:
                continue
            cands = []
            for v in (0, 1):
                used = set(assign[v][assign[v] >= 0].tolist())
                cands.append([assign[v, k]] if assign[v, k] >= 0 else [j for j in range(len(dets[v])) if j not in used])
            if not cands[0] or not cands[1]:
                continue
            i, j = np.meshgrid(cands[0], cands[1], indexing="ij")
            i, j = i.ravel(), j.ravel()
            uv = np.stack([dets[0].uv_px[i], dets[1].uv_px[j]])
            x = refine(self.cams[:2], triangulate_dlt(self.cams[:2], uv), uv, tri.refine_iterations)
            ok = np.nanmax(reprojection_errors(self.cams[:2], x, uv), axis=0) <= tri.max_reprojection_error_px
            for step in (-1, 1):
                kk = k + step
                while 0 <= kk < self.n and not known[kk]:
                    kk += step
                if 0 <= kk < self.n:
                    ok &= np.linalg.norm(x - ref[kk], axis=1) <= limit * abs(kk - k)
            if not ok.any():
                continue
            best = int(np.argmin(np.where(ok, np.linalg.norm(x - pred[k], axis=1), np.inf)))
            assign[0, k], assign[1, k] = i[best], j[best]
            ref[k], known[k] = x[best], True
            changed = True
        return changed

    def _uv(self, dets: list[Detections], assign: np.ndarray) -> np.ndarray:
        uv = np.full((len(self.cams), self.n, 2), np.nan)
        for v, d in enumerate(dets):
            m = assign[v] >= 0
            uv[v, m] = d.uv_px[assign[v, m]]
        return uv

    def _localise(self, dets, assign, pred, gates, anchors=None):
        """3D positions from the per-view matches: two-view triangulation, checks, one-view rays; arc-length check."""
        tri = self.cfg.triangulation
        for _ in range(self.n):
            uv = self._uv(dets, assign)
            seen_v = assign >= 0
            n_views = seen_v.sum(axis=0)
            pos = np.full((self.n, 3), np.nan)
            reproj = np.full(self.n, np.nan)
            two = n_views >= 2
            if two.any():
                x = refine(self.cams, triangulate_dlt(self.cams, uv), uv, tri.refine_iterations)
                err = reprojection_errors(self.cams, x, uv)  # (V, N)
                worst = np.nanmax(np.where(seen_v, err, np.nan), axis=0, initial=0.0) if two.any() else None
                # 3D gate (twice the pixel gate's radius) only for markers triangulated last frame: after one-view
                # frames the prediction's depth may be the error, and the pair is what corrects it. It catches a ghost
                # pair (two markers near one epipolar line, matched crosswise) that the reprojection check cannot.
                far = (np.linalg.norm(x - pred, axis=1) > 2.0 * gates) & (self.last_views_seen >= 2)
                bad = two & ((worst > tri.max_reprojection_error_px) | ~np.all(np.isfinite(x), axis=1) | far
                             | (ray_angle_deg(self.cams, np.nan_to_num(x)) < tri.min_ray_angle_deg))
                if anchors is not None:  # an end marker is in its gripper: a point elsewhere is another bead
                    for k, g in ((0, anchors[0]), (self.n - 1, anchors[1])):
                        if two[k] and np.linalg.norm(x[k] - g) > self.cfg.tracking.anchor_tolerance_m:
                            assign[:, k] = -1
                            bad[k] = True
                for k in np.nonzero(bad)[0]:
                    if (assign[:, k] >= 0).sum() >= 2:
                        assign[self._worse_view(k, uv, pred), k] = -1
                if bad.any():
                    continue
                pos[two] = x[two]
                reproj[two] = worst[two]
            one = n_views == 1
            if one.any():
                # a one-view marker lies on its ray, at the point nearest where the triangulated markers around it
                # put it (the fill-in between them): bounded by its neighbours, so its depth cannot drift
                base = np.where(two[:, None], pos, 0.0)
                known3 = self._known(two, anchors, base)
                ref = self.chain.fill(base, known3) if known3.any() else pred
                for k in np.nonzero(one)[0]:
                    v = int(np.nonzero(seen_v[:, k])[0][0])
                    pos[k] = closest_on_ray(self.cams[v], uv[v, k][None], ref[k][None])[0]
            if anchors is not None:  # a one-view end marker whose ray misses its gripper is another bead
                for k, g in ((0, anchors[0]), (self.n - 1, anchors[1])):
                    if one[k] and np.linalg.norm(pos[k] - g) > self.cfg.tracking.anchor_tolerance_m:
                        assign[:, k] = -1
                        one[k] = False
                        n_views[k] = 0
                        pos[k] = np.nan
            # arc-length check between matched neighbours: the worse match (relative to its gate) goes
            seen = n_views > 0
            limit = self.spacing_m * (1.0 + self.cfg.tracking.spacing_slack)
            broken = [k for k in range(self.n - 1) if seen[k] and seen[k + 1] and np.linalg.norm(pos[k + 1] - pos[k]) > limit]
            if not broken:
                views = n_views
                w = np.ones(self.n)
                for v, d in enumerate(dets):
                    m = assign[v] >= 0
                    w[m] = np.minimum(w[m], d.weight[assign[v, m]])
                conf = np.where(views >= 2, w, np.where(views == 1, self.cfg.tracking.single_view_confidence * w, 0.0))
                self._matches = assign.copy()
                return pos, views, conf, reproj
            k = broken[0]
            dev = np.linalg.norm(pos[[k, k + 1]] - pred[[k, k + 1]], axis=1) / gates[[k, k + 1]]
            drop = k if dev[0] >= dev[1] else k + 1
            assign[:, drop] = -1
        raise RuntimeError("localisation did not settle")

    def _worse_view(self, k: int, uv: np.ndarray, pred: np.ndarray) -> int:
        """The view whose detection of marker k lies farther (in px) from its predicted projection."""
        dists = [np.linalg.norm(cam.project(pred[k][None])[0] - uv[v, k]) if np.all(np.isfinite(uv[v, k])) else -1.0
                 for v, cam in enumerate(self.cams)]
        return int(np.argmax(dists))

    # ------------------------------------------------------------------ start-up
    def _initialise(self, dets: list[Detections], anchors, commit: bool = True):
        """Order the markers afresh from gripper 0 through the epipolar-consistent two-view points.

        commit=False: a trial ordering (the track is kept); the hidden markers are then filled in by straight lines.
        """
        if anchors is None:
            return None
        d0, d1 = dets[0], dets[1]
        if len(d0) == 0 or len(d1) == 0:
            return None
        i, j = np.meshgrid(np.arange(len(d0)), np.arange(len(d1)), indexing="ij")
        i, j = i.ravel(), j.ravel()
        uv = np.full((len(self.cams), len(i), 2), np.nan)
        uv[0], uv[1] = d0.uv_px[i], d1.uv_px[j]
        tri = self.cfg.triangulation
        x = refine(self.cams[:2], triangulate_dlt(self.cams[:2], uv[:2]), uv[:2], tri.refine_iterations)
        err = np.nanmax(reprojection_errors(self.cams[:2], x, uv[:2]), axis=0)
        ok = (err <= tri.max_reprojection_error_px) & np.all(np.isfinite(x), axis=1)
        ok &= ray_angle_deg(self.cams[:2], np.nan_to_num(x)) >= tri.min_ray_angle_deg
        ci, cj, cx, cerr = i[ok], j[ok], x[ok], err[ok]
        order = np.argsort(cerr, kind="stable")  # best pairs first: ties in the chain growth favour them
        ci, cj, cx = ci[order], cj[order], cx[order]
        t = self.cfg.tracking
        def conflicts(q):
            return np.nonzero((ci == ci[q]) | (cj == cj[q]))[0]

        if t.ordering == "global":
            chain = order_globally(cx, self.n, self.spacing_m, t.spacing_slack, t.max_gap, anchors[0], anchors[1], t.anchor_tolerance_m, conflicts)
            if chain is None or int((chain >= 0).sum()) < t.min_visible:
                return None
        else:
            chain = order_between_grippers(cx, self.n, self.spacing_m, t.spacing_slack, t.max_gap, anchors[0], anchors[1], t.anchor_tolerance_m, conflicts)
            if chain is None or int((chain >= 0).sum()) < t.min_visible:
                return None
            # grown from gripper 1 the chain must come out the same: where a marker is missing among the two-view points
            # (seen in one view only) a bent fiber can let the chain skip it without a gap, shifting every identity after it
            back = order_between_grippers(cx, self.n, self.spacing_m, t.spacing_slack, t.max_gap, anchors[1], anchors[0], t.anchor_tolerance_m, conflicts)
            if back is None or not np.array_equal(chain, back[::-1]):
                return None
        assign = np.full((len(self.cams), self.n), -1)
        m = chain >= 0
        assign[0, m], assign[1, m] = ci[chain[m]], cj[chain[m]]
        if commit:
            self.chain.reset()
        gates = np.full(self.n, t.gate_max_m)
        pos = np.full((self.n, 3), np.nan)
        pos[m] = cx[chain[m]]
        known = self._known(m, anchors, pos)
        filled = ChainState(t, self.spacing_m).fill(np.where(known[:, None], pos, 0.0), known)
        return self._localise(dets, assign, filled, gates, anchors)

    # ------------------------------------------------------------------ output
    def _known(self, seen: np.ndarray, anchors, pos: np.ndarray) -> np.ndarray:
        """Seen markers, plus the ends at their grippers (written into pos) when hidden."""
        known = seen.copy()
        if anchors is not None:
            for k, g in ((0, anchors[0]), (self.n - 1, anchors[1])):
                if not seen[k]:
                    pos[k] = g
                    known[k] = True
        return known

    def _finish(self, pos, views, conf, reproj, anchors, ts, problems) -> Keypoints:
        seen = views > 0
        t = self.cfg.tracking
        if int(seen.sum()) < t.min_visible:
            return self._lost(f"only {int(seen.sum())} markers seen (< {t.min_visible})", ts)
        pos = np.where(seen[:, None], pos, 0.0)
        if anchors is not None and t.end_markers == "gripper":  # the grippers hold the ends: their TCPs are the positions
            pos[0], pos[-1] = anchors[0], anchors[1]
            seen = seen.copy()
            conf = conf.copy()
            conf[0] = conf[-1] = 1.0
        known = self._known(seen, anchors, pos)
        if anchors is not None and t.end_markers == "gripper":
            known[0] = known[-1] = True
        pos = self.chain.fill(pos, known)
        gap = run = 0
        for kn in known:
            run = 0 if kn else run + 1
            gap = max(gap, run)
        self.chain.commit(pos, views >= 2, known)
        self.last_views_seen = views.astype(int)
        self.last_view_matches = self._matches
        self.last_reprojection_px = reproj
        reasons = list(problems)
        if gap > t.max_gap:
            self.chain.lose()
            return self._emit(pos, np.zeros(self.n), SensorStatus.LOST, f"{gap} consecutive markers hidden in every view (> {t.max_gap})", ts)
        hidden = np.nonzero(~known)[0].tolist()
        single = np.nonzero(views == 1)[0].tolist()
        if hidden:
            reasons.append(f"hidden in every view {hidden}")
        if single:
            reasons.append(f"seen in one view {single}")
        anchored_end = known & ~seen  # only the ends can be known without being seen
        if anchors is not None and t.end_markers == "gripper":
            anchored_end[[0, -1]] = True
        full = bool(np.all(((views >= 2) & (conf >= 1.0)) | anchored_end))
        status = SensorStatus.OK if full and not problems else SensorStatus.DEGRADED
        if status == SensorStatus.DEGRADED and not reasons:
            reasons.append("partly hidden markers")
        return self._emit(pos, conf, status, "; ".join(reasons), ts)

    def _lost(self, reason: str, ts: float) -> Keypoints:
        self.chain.lose()
        pos = self.chain.pos.copy() if self.chain.pos is not None else np.zeros((self.n, 3))
        self.last_views_seen = np.zeros(self.n, dtype=int)
        self.last_view_matches = np.full((len(self.cams), self.n), -1)
        return self._emit(pos, np.zeros(self.n), SensorStatus.LOST, reason, ts)

    def _emit(self, pos, conf, status, reason, ts) -> Keypoints:
        self.last_reason = reason
        return Keypoints(positions_m=np.asarray(pos, dtype=np.float64).copy(), confidence=np.asarray(conf, dtype=np.float64).copy(), status=status, timestamp_s=ts)

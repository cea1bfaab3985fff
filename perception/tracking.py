"""Marker ordering, identity and fill-in across frames (2D, table plane).

Identity: each frame the N tracked markers are matched to the M detections by one optimal assignment
(`scipy.optimize.linear_sum_assignment`) on a cost that adds, to the squared distance from each marker's
constant-velocity prediction, a penalty for breaking the fiber's inextensibility — a detection assigned to
marker k must lie within the arc spacing s (plus slack) of the predictions of k−1 and k+1. Every marker
may also stay unmatched at the cost of the gate, so a spurious blob or a bead of another fiber segment
passing close by (a crossing) is left out rather than swapped in. (A hidden marker's gate widens once its
fill-in has aged — `inner_gate_delay_frames` — so that a marker reappearing away from its estimate is taken
back; a spurious blob near a marker hidden that long can then be taken for it: the price of re-acquisition,
bounded by the chord rules.) After the assignment, matches that break
the chord ≤ s(1+slack) rule with an already matched neighbour are dropped (the worse of the pair), so a
swap cannot survive even when predictions were poor.

Fill-in: a hidden stretch between two known markers (seen, or the clip for marker 0, or the gripper for the
last marker when its position is given from the arm's kinematics) gets its most recently *measured* shape,
moved by a blend of two rigid motions (2D rotation + translation, Kabsch): the one that carries the known
markers before the gap from then to now, and the one for the markers after it, weighted by the position in
the gap — so a stretch that bends while hidden stays attached at both ends. Moving a measured shape rather
than last frame's estimate keeps the noise from accumulating. That memory is exact while the two sides move
as one rigid body; when they have turned or closed up relative to each other since (the arm passing over a
fiber it is dragging), the hidden part has bent, and the cubic Hermite curve through the known neighbours
is the better guess. `interior_fill: auto` weighs the two by exp(−(Δθ/θ₀ + Δc/c₀)²), Δθ the relative turn of
the two sides and Δc the change of the gap's chord (in spacings); measured on the rig bench (seed 0, arm over
markers 6–7 for 66 frames) the fill-in median error was memory 5.3 mm, Hermite 2.2 mm, auto 2.2 mm.
A hidden stretch at the gripper end without a gripper anchor is moved with the last seen markers
(`end_fill: rigid`; continued straight along the last seen tangent if it was never measured) or extrapolated
with its decaying velocity (`velocity`). All are then projected onto the chain constraints |p_k − p_{k±1}| ≤ s.
Filled-in markers carry confidence 0.

Status: ``ok`` — every marker is seen or anchored (marker 0 at the clip; the last one at the gripper when its
position is given); ``degraded`` — some are filled in or only partly visible; ``lost`` — too few seen, a gap longer
than ``max_gap``, an unanchored end stretch of more than ``max_unanchored_tail`` markers extrapolated for more than
``max_hidden_frames``, or no ordering possible. A single last marker hidden under the gripper without a gripper
anchor stays ``degraded`` (it is within one arc spacing of a seen marker), and so does a hidden stretch between
known markers however long it lasts: its fill-in is bounded by the known markers on both sides and the arc length.

Initialisation (first frame, after `reset`, or after the track was lost for too long): the chain is grown from
the clip — the clip position is an input, known from the cell — to the nearest unused detection at about the
arc spacing, preferring the straightest continuation, skipping up to `max_gap` hidden markers.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from coiler.core.errors import ConfigError
from coiler.core.types import SensorStatus
from perception.chain_growth import grow_chain
from perception.config import TrackingConfig

_BIG = 1.0e6


@dataclass(frozen=True)
class TrackResult:
    """One tracking step.

    positions_m: (N, 2) table-frame xy, clip first; seen: (N,) bool; detection_index: (N,) int, index of the
    matched detection or −1; confidence: (N,) in [0, 1]; status; reason: why degraded/lost ('' when ok).
    """

    positions_m: np.ndarray
    seen: np.ndarray
    detection_index: np.ndarray
    confidence: np.ndarray
    status: SensorStatus
    reason: str


def _rigid_2d(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (2, 2) and translation (2,) best mapping src (K, 2) onto dst (K, 2) (Kabsch; K=1 → pure translation)."""
    if len(src) == 1:
        return np.eye(2), dst[0] - src[0]
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, d]) @ u.T
    return rot, cd - rot @ cs


class MarkerTracker:
    """Keeps the identity of N fiber markers across frames.

    spacing_m: arc length between neighbouring markers (fiber length / (N − 1)); clip_xy_m: (2,) table-frame
    position of marker 0 (the clipped end), from the task / cell layout; clip_heading_rad: optional direction in
    which the clamp holds the fiber leaving the clip (rad from table +x): the tangent of fill-ins next to the clip.
    """

    def __init__(self, cfg: TrackingConfig, spacing_m: float, clip_xy_m, clip_heading_rad: float | None = None) -> None:
        if not spacing_m > 0:
            raise ConfigError(f"marker tracker: spacing_m must be > 0 (fiber length / (n_markers - 1)), got {spacing_m}")
        clip = np.asarray(clip_xy_m, dtype=np.float64).reshape(-1)
        if clip.shape != (2,) or not np.all(np.isfinite(clip)):
            raise ConfigError(f"marker tracker: clip_xy_m must be 2 finite numbers (table frame, m), got {clip_xy_m!r}")
        self.cfg = cfg
        self.n = cfg.n_markers
        self.spacing_m = float(spacing_m)
        self.max_chord_m = self.spacing_m * (1.0 + cfg.spacing_slack)
        self.clip_xy_m = clip
        self._clip_dir = None
        if clip_heading_rad is not None:
            if not math.isfinite(clip_heading_rad):
                raise ConfigError(f"marker tracker: clip_heading_rad must be finite, got {clip_heading_rad}")
            self._clip_dir = np.array([math.cos(clip_heading_rad), math.sin(clip_heading_rad)])
        self.reset()

    def reset(self) -> None:
        """Forget the track; the next frame initialises from the clip."""
        self._pos: np.ndarray | None = None  # (N, 2) last estimate
        self._vel = np.zeros((self.n, 2))  # per-frame displacement
        self._hidden_for = np.zeros(self.n, dtype=int)
        self._lost_frames = 0
        self._end_anchor: np.ndarray | None = None
        self._pending: np.ndarray | None = None
        # recent (positions (N, 2), seen (N,)) pairs, newest last: the shape memory for fill-in
        self._history: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.cfg.max_hidden_frames + 2)

    @property
    def initialised(self) -> bool:
        return self._pos is not None

    def predicted_m(self) -> np.ndarray | None:
        """(N, 2) where the markers are expected in the next frame (None before initialisation or after a lost frame)."""
        if self._pos is None or self._lost_frames > 0:
            return None
        return self._pos + self.cfg.velocity_gain * self._vel

    # ------------------------------------------------------------------ public step
    def update(self, points_m: np.ndarray, weights: np.ndarray, end_xy_m: np.ndarray | None = None) -> TrackResult:
        """Advance one frame with the detections' table-frame xy (M, 2) and weights (M,) in (0, 1]. Never raises.

        end_xy_m: optional (2,) position of the last marker known from outside the image — the gripper holds the
        fiber's end, so the arm's forward kinematics give it. Used only while that marker is hidden (as an anchor
        of the fill-in, confidence still 0); a non-finite value is ignored.
        """
        self._end_anchor = None
        if end_xy_m is not None:
            e = np.asarray(end_xy_m, dtype=np.float64).reshape(-1)
            if e.shape == (2,) and np.all(np.isfinite(e)):
                self._end_anchor = e
        points_m = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        weights = np.asarray(weights, dtype=np.float64).reshape(-1)
        finite = np.all(np.isfinite(points_m), axis=1)
        points_m, weights = points_m[finite], weights[finite]
        index_map = np.nonzero(finite)[0]
        prev = self._pos
        assign = None
        if prev is not None:
            assign = self._associate(points_m)
            if int((assign >= 0).sum()) < self.cfg.min_visible:  # the track broke: start afresh from the clip
                assign = None
            else:
                assign = self._maybe_reorder(points_m, weights, assign)
                if assign is None:
                    prev = None  # re-ordered from the clip: a fresh start
        if assign is None and self._pending is not None:
            assign, self._pending = self._pending, None
        elif assign is None:
            assign = self._initialise(points_m)
            prev = None
            if assign is None:
                return self._lost(f"cannot order the markers from the clip ({len(points_m)} blobs)", self._pos)
        seen = assign >= 0
        n_seen = int(seen.sum())
        if n_seen < self.cfg.min_visible:
            return self._lost(f"only {n_seen} markers seen (< {self.cfg.min_visible})", prev)
        pos = self._fill(points_m, assign, prev)
        known = self._known(assign, points_m)[1]  # seen, or the clip / gripper anchor
        gap = self._longest_gap(known)
        det_index = np.where(seen, index_map[np.maximum(assign, 0)], -1)
        conf = np.where(seen, weights[np.maximum(assign, 0)], 0.0)
        if self.cfg.trust_clip and seen[0]:  # clamped: the bead is where the clip is (the clip block may hide part of it)
            pos[0], conf[0] = self.clip_xy_m, 1.0
        last = self.n - 1
        if self._end_anchor is not None and seen[last] and conf[last] < 1.0:
            # the last bead partly under the gripper: its centroid is biased; lean on the kinematics by the hidden share
            pos[last] = conf[last] * pos[last] + (1.0 - conf[last]) * self._end_anchor
        # state update
        if prev is not None:
            new_vel = pos - prev
            self._vel = np.where(seen[:, None], new_vel, self._vel * self.cfg.hidden_velocity_decay)
        self._hidden_for = np.where(known, 0, self._hidden_for + 1)
        self._pos = pos
        if prev is None:
            self._history.clear()
        self._history.append((pos.copy(), known))
        self._lost_frames = 0
        if gap > self.cfg.max_gap:
            return self._result(pos, seen, det_index, conf, SensorStatus.LOST, f"{gap} consecutive markers hidden (> {self.cfg.max_gap})")
        tail = np.arange(self.n) > np.nonzero(known)[0].max()  # an unanchored end stretch: extrapolated, not interpolated
        if int(tail.sum()) > self.cfg.max_unanchored_tail and int(self._hidden_for[tail].max()) > self.cfg.max_hidden_frames:
            k = int(np.nonzero(tail)[0][np.argmax(self._hidden_for[tail])])
            return self._result(pos, seen, det_index, conf, SensorStatus.LOST, f"marker {k} extrapolated for {self._hidden_for[k]} frames")
        if not known.all() or np.any(conf[seen] < 1.0):
            hidden = np.nonzero(~known)[0].tolist()
            return self._result(pos, seen, det_index, conf, SensorStatus.DEGRADED, f"hidden markers {hidden}" if hidden else "partly hidden markers")
        return self._result(pos, seen, det_index, conf, SensorStatus.OK, "")

    def miss(self, reason: str) -> TrackResult:
        """A frame with nothing usable (bad image, no markers): lost status, the state is kept for a short while."""
        return self._lost(reason, self._pos)

    # ------------------------------------------------------------------ internals
    def _result(self, pos, seen, det_index, conf, status, reason) -> TrackResult:
        return TrackResult(pos.copy(), seen.copy(), det_index.astype(int), conf.astype(np.float64), status, reason)

    def _lost(self, reason: str, prev: np.ndarray | None) -> TrackResult:
        self._lost_frames += 1
        if self._pos is not None and self._lost_frames > self.cfg.max_hidden_frames:
            self.reset()
            self._lost_frames = self.cfg.max_hidden_frames + 1
        pos = prev.copy() if prev is not None else np.tile(self.clip_xy_m, (self.n, 1))
        none = np.zeros(self.n, dtype=bool)
        return TrackResult(pos, none, np.full(self.n, -1), np.zeros(self.n), SensorStatus.LOST, reason)

    @staticmethod
    def _longest_gap(seen: np.ndarray) -> int:
        best = run = 0
        for s in seen:
            run = 0 if s else run + 1
            best = max(best, run)
        return best

    def _initialise(self, pts: np.ndarray) -> np.ndarray | None:
        """Grow the chain from the clip (`chain_growth.grow_chain`). Returns assign (N,) detection index or −1, or None."""
        grown = grow_chain(pts, self.n, self.spacing_m, self.max_chord_m, self.cfg.max_gap, self.clip_xy_m, self.cfg.clip_tolerance_m)
        if grown is None:
            return None
        assign = grown[0]
        if int((assign >= 0).sum()) < self.cfg.min_visible:
            return None
        return assign

    def _maybe_reorder(self, pts: np.ndarray, weights: np.ndarray, assign: np.ndarray) -> np.ndarray | None:
        """Full beads left unexplained while markers are hidden: does ordering afresh from the clip explain the image better?

        After a violent motion the track can settle into a consistent but shifted identity (markers k.. taken by the
        beads of k−2..; the hidden ones squeezed in between), which no local check rejects. A fresh chain from the
        clip that sees at least `reorder_margin` more markers replaces it (returns None, with the new assignment
        kept in `_pending`); a single spurious blob can add only one, so it never triggers this.
        """
        hidden = int((assign < 0).sum())
        used = np.zeros(len(pts), dtype=bool)
        used[assign[assign >= 0]] = True
        free_full = int(np.sum(~used & (weights >= 1.0)))
        if hidden < self.cfg.reorder_margin or free_full < self.cfg.reorder_margin:
            return assign
        fresh = self._initialise(pts)
        if fresh is None or int((fresh >= 0).sum()) < int((assign >= 0).sum()) + self.cfg.reorder_margin:
            return assign
        self._pending = fresh
        return None

    def _match(self, pts: np.ndarray, pred: np.ndarray, gate: np.ndarray, rows: np.ndarray, free: np.ndarray) -> dict[int, int]:
        """Optimal assignment of markers `rows` to detections `free` against predictions pred (N, 2) with per-marker gates."""
        if len(rows) == 0 or len(free) == 0:
            return {}
        n = self.n
        cand = pts[free]
        diff = pred[rows][:, None, :] - cand[None, :, :]
        cost = np.einsum("rmk,rmk->rm", diff, diff)
        for nb in (-1, 1):  # inextensibility: the detection must be within reach of both neighbours' predictions
            idx = rows + nb
            valid = (idx >= 0) & (idx < n)
            dn = np.linalg.norm(pred[np.clip(idx, 0, n - 1)][:, None, :] - cand[None, :, :], axis=2)
            cost += np.where(valid[:, None], 4.0 * np.maximum(dn - self.max_chord_m, 0.0) ** 2, 0.0)
        g2 = (gate[rows] ** 2)[:, None]
        cost = np.where(cost > g2, _BIG, cost)
        r = len(rows)
        full = np.full((r, len(free) + r), _BIG)
        full[:, : len(free)] = cost
        full[np.arange(r), len(free) + np.arange(r)] = g2[:, 0]
        ri, ci = linear_sum_assignment(full)
        return {int(rows[a]): int(free[c]) for a, c in zip(ri, ci) if c < len(free) and full[a, c] < _BIG}

    def _associate(self, pts: np.ndarray) -> np.ndarray:
        """Detections → markers: assignment against the constant-velocity predictions, a second pass for the markers
        left over against their fill-in from the matched ones, then the chord check."""
        n, m = self.n, len(pts)
        assign = np.full(n, -1)
        if m == 0:
            return assign
        cfg = self.cfg
        pred = self._pos + cfg.velocity_gain * self._vel
        pred[0] = self._pos[0] if self._hidden_for[0] == 0 else self.clip_xy_m
        if self._end_anchor is not None:
            pred[n - 1] = self._end_anchor  # the gripper holds it: better than extrapolating
        speed = np.linalg.norm(self._vel, axis=1)
        gate = np.minimum(cfg.gate_m + cfg.gate_speed_gain * speed, cfg.gate_max_m)
        for k, j in self._match(pts, pred, gate, np.arange(n), np.arange(m)).items():
            assign[k] = j
        self._chord_check(pts, assign, pred)
        missing = np.nonzero(assign < 0)[0]
        if 0 < len(missing) < n - 1:
            filled = self._fill(pts, assign, self._pos)
            free = np.setdiff1d(np.arange(m), assign[assign >= 0])
            seen_k = np.nonzero(assign >= 0)[0]
            end = missing > (seen_k.max() if len(seen_k) else -1)  # hidden stretch at the gripper end: uncertain
            if self._end_anchor is not None:
                end[:] = False  # the gripper anchors it: its fill-in is an interpolation
            # the fill-in ages: its gate widens with the time hidden (faster for an extrapolated end stretch)
            age = self._hidden_for[missing] + 1
            widen = np.where(end, cfg.gate_growth_m * age, cfg.inner_gate_growth_m * np.maximum(age - cfg.inner_gate_delay_frames, 0))
            gate2 = gate.copy()
            gate2[missing] = np.minimum(gate[missing] + widen, cfg.gate_max_m)
            for k, j in self._match(pts, filled, gate2, missing, free).items():
                assign[k] = j
            self._chord_check(pts, assign, filled)
        return assign

    def _chord_check(self, pts: np.ndarray, assign: np.ndarray, pred: np.ndarray) -> None:
        """Unmatch, in place, the worse (farther from its prediction) of any matched neighbours farther apart than allowed."""
        for _ in range(self.n):
            bad = None
            for k in range(self.n - 1):
                a, b = assign[k], assign[k + 1]
                if a >= 0 and b >= 0 and np.linalg.norm(pts[a] - pts[b]) > self.max_chord_m:
                    bad = k if np.linalg.norm(pts[a] - pred[k]) >= np.linalg.norm(pts[b] - pred[k + 1]) else k + 1
                    break
            if bad is None:
                return
            assign[bad] = -1

    def _known(self, assign: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 2) and mask (N,) of the markers known this frame: seen, the clip (marker 0), the gripper anchor."""
        n = self.n
        known = assign >= 0
        pos = np.zeros((n, 2))
        pos[known] = pts[assign[known]]
        if not known[0]:
            pos[0], known[0] = self.clip_xy_m, True
        if self._end_anchor is not None and not known[n - 1]:
            pos[n - 1], known[n - 1] = self._end_anchor, True
        return pos, known

    def _fill(self, pts: np.ndarray, assign: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
        """Positions (N, 2): measured where seen, the clip / gripper anchors, filled in elsewhere, chain-constrained."""
        n = self.n
        pos, known = self._known(assign, pts)
        ks = np.nonzero(known)[0]
        if prev is None:  # initialisation: straight-line interpolation between the known markers, extrapolated beyond
            for d in range(2):
                pos[:, d] = np.interp(np.arange(n), ks, pos[ks, d])
            if ks[-1] < n - 1 and len(ks) >= 2:
                step = (pos[ks[-1]] - pos[ks[-2]]) / max(ks[-1] - ks[-2], 1)
                for k in range(ks[-1] + 1, n):
                    pos[k] = pos[k - 1] + step
            return self._constrain(pos, known)
        k = 1
        while k < n:
            if known[k]:
                k += 1
                continue
            a = k - 1  # known (marker 0 always is)
            b = k
            while b < n and not known[b]:
                b += 1
            hidden = np.arange(k, b)
            if b < n:  # interior gap: remembered shape, blended rigid motions of the known markers on either side
                side_a = [i for i in (a - 1, a) if i >= 0 and known[i]]
                side_b = [i for i in (b, b + 1) if i < n and known[i]]
                src = self._shape_memory(hidden, side_a + side_b, prev)
                if a == 0 and self._clip_dir is not None:  # the clamp also fixes the fiber's direction at the clip
                    behind = self.clip_xy_m - self.spacing_m * self._clip_dir
                    rot_a, tr_a = _rigid_2d(np.vstack([behind, src[0]]), np.vstack([behind, pos[0]]))
                else:
                    rot_a, tr_a = _rigid_2d(src[side_a], pos[side_a])
                if len(side_b) == 2:
                    rot_b, tr_b = _rigid_2d(src[side_b], pos[side_b])
                else:  # one known marker beyond the gap (e.g. the gripper): side a's rotation, translated onto it
                    rot_b, tr_b = rot_a, pos[b] - rot_a @ src[b]
                w = ((hidden - a) / (b - a))[:, None]
                memory = (1.0 - w) * (src[hidden] @ rot_a.T + tr_a) + w * (src[hidden] @ rot_b.T + tr_b)
                mode = self.cfg.interior_fill
                if mode == "memory":
                    pos[hidden] = memory
                else:
                    curve = self._hermite(pos, known, a, b, w[:, 0])
                    if mode == "hermite":
                        pos[hidden] = curve
                    else:  # auto: trust the memory as far as the two sides moved as one rigid body since then
                        bend = abs(math.atan2(rot_a[1, 0], rot_a[0, 0]) - math.atan2(rot_b[1, 0], rot_b[0, 0]))
                        bend = min(bend, 2 * math.pi - bend)
                        stretch = abs(np.linalg.norm(pos[b] - pos[a]) - np.linalg.norm(src[b] - src[a])) / self.spacing_m
                        change = bend / self.cfg.fill_bend_scale_rad + stretch / self.cfg.fill_chord_scale
                        trust = math.exp(-change * change)
                        pos[hidden] = trust * memory + (1.0 - trust) * curve
                k = b
                continue
            anchors = [i for i in (a - 2, a - 1, a) if i >= 0 and known[i]]
            src = self._shape_memory(hidden, anchors, None)
            if self.cfg.end_fill == "rigid" and src is not None and len(anchors) >= 2:
                # gripper end hidden, its shape measured recently: moved with the last known markers
                rot, tr = _rigid_2d(src[anchors], pos[anchors])
                pos[hidden] = src[hidden] @ rot.T + tr
            elif self.cfg.end_fill == "rigid" and a >= 1:
                # never measured (e.g. always under the gripper): straight on along the last known tangent
                t = pos[a] - pos[a - 1]
                t /= max(float(np.linalg.norm(t)), 1e-9)
                pos[hidden] = pos[a] + self.spacing_m * (hidden - a)[:, None] * t
            else:  # decaying constant-velocity extrapolation
                pos[hidden] = prev[hidden] + self.cfg.velocity_gain * self._vel[hidden]
            k = b
        return self._constrain(pos, known)

    def _hermite(self, pos: np.ndarray, known: np.ndarray, a: int, b: int, w: np.ndarray) -> np.ndarray:
        """Points (len(w), 2) at parameters w ∈ (0, 1) of the cubic Hermite curve from marker a to b.

        End tangents: the chords to the known neighbours outside the gap (the gap's chord where there is none),
        scaled to the stretch's arc length (b − a)·s. (Tangents of the circles through three markers are exact on a
        circular arc, but amplified the centroid noise of partly hidden neighbours on the rig: fill-in median 3.6 mm
        against 2.2 mm with chords.)
        """
        pa, pb = pos[a], pos[b]
        chord = pb - pa
        if a >= 1 and known[a - 1]:
            ta = pa - pos[a - 1]
        elif a == 0 and self._clip_dir is not None:
            ta = self._clip_dir
        else:
            ta = chord
        tb = pos[b + 1] - pb if b + 1 < self.n and known[b + 1] else chord
        arc = (b - a) * self.spacing_m
        ta = ta / max(float(np.linalg.norm(ta)), 1e-12) * arc
        tb = tb / max(float(np.linalg.norm(tb)), 1e-12) * arc
        w = w[:, None]
        h00, h10 = 2 * w**3 - 3 * w**2 + 1, w**3 - 2 * w**2 + w
        h01, h11 = -2 * w**3 + 3 * w**2, w**3 - w**2
        return h00 * pa + h10 * ta + h01 * pb + h11 * tb

    def _shape_memory(self, hidden: np.ndarray, anchors: list[int], prev: np.ndarray | None) -> np.ndarray | None:
        """The newest remembered positions (N, 2) in which `hidden` and `anchors` were all known (else `prev`).

        Moving that measured shape, rather than last frame's filled-in one, keeps fill-in noise from accumulating.
        """
        need = np.concatenate([hidden, np.asarray(anchors, dtype=int)])
        for pos, known in reversed(self._history):
            if known[need].all():
                return pos
        return prev

    def _constrain(self, pos: np.ndarray, fixed: np.ndarray) -> np.ndarray:
        """Project the free (hidden) markers so every chord to a neighbour is ≤ the arc spacing (Gauss–Seidel sweeps).

        fixed: (N,) seen or anchored markers, which do not move. Plain floats: ≤ 24 pairs, called every frame.
        """
        if fixed.all():
            return pos
        s = self.spacing_m
        pairs = [k for k in range(self.n - 1) if not (fixed[k] and fixed[k + 1])]
        order = pairs + pairs[::-1]
        xs, ys = pos[:, 0].tolist(), pos[:, 1].tolist()
        fx = fixed.tolist()
        for _ in range(10):
            moved = False
            for i in order:
                j = i + 1
                dx, dy = xs[j] - xs[i], ys[j] - ys[i]
                L = math.hypot(dx, dy)
                if L <= s * (1.0 + 1e-9) or L < 1e-12:
                    continue
                moved = True
                cx, cy = (L - s) * dx / L, (L - s) * dy / L
                if fx[i]:
                    xs[j] -= cx
                    ys[j] -= cy
                elif fx[j]:
                    xs[i] += cx
                    ys[i] += cy
                else:
                    xs[i] += 0.5 * cx
                    ys[i] += 0.5 * cy
                    xs[j] -= 0.5 * cx
                    ys[j] -= 0.5 * cy
            if not moved:
                break
        return np.column_stack([xs, ys])

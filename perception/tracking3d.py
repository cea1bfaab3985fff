"""The 3D marker chain between two grippers: ordering at start-up, prediction, fill-in of hidden markers, status.

Both ends are held (marker 0 by gripper 0, the last marker by gripper 1) and the grippers' TCP positions are known
from the arms' kinematics, so both ends of every hidden stretch are anchored: a marker hidden in both views is
filled in between its nearest known neighbours (seen in at least one view, or a gripper) by moving the stretch's
last estimate with the rotation that carries its old chord onto the new one, plus a correction spread along the
stretch so it ends on the far neighbour; before any estimate exists, by straight interpolation. Filled-in markers
are then projected onto the chain constraint |p_k − p_{k±1}| ≤ s and carry confidence 0.

Ordering (first frame, after a lost track): `order_globally` — the cheapest chain of n markers from gripper 0 to
gripper 1 through the two-view candidate points (chords near the arc spacing s, up to `max_gap` hidden markers in a
row), found by dynamic programming, so a ghost path from wrong two-view pairings must still reach gripper 1 with the
right marker count; or `order_between_grippers` — grown greedily from gripper 0, preferring the straightest
continuation, accepted only if the chain's last marker can reach gripper 1 within the arc length left.
"""

from __future__ import annotations

import numpy as np

from coiler.core.geometry import min_rotation
from perception.chain_growth import grow_chain
from perception.multiview_config import MultiViewTrackingConfig


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction a to direction b (identity for zero or opposite vectors)."""
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-12 or nb < 1e-12:
        return np.eye(3)
    turn = min_rotation(a / na, b / nb)
    return np.eye(3) if turn is None else turn


def order_between_grippers(candidates_m: np.ndarray, n: int, spacing_m: float, slack: float, max_gap: int, start_m: np.ndarray,
                           end_m: np.ndarray | None, start_tolerance_m: float, conflicts=None) -> np.ndarray | None:
    """Order candidate points (K, 3) from `start_m` (gripper 0) by `chain_growth.grow_chain`: (n,) candidate index per
    marker or −1; None if it fails — also when the chain's last marker cannot reach `end_m` (gripper 1) within the arc
    length left (a wrong turn or ghost points somewhere) or leaves more than `max_gap` markers at the far end.

    conflicts(i) → indices of candidates that cannot be used together with candidate i (they share a detection).
    """
    max_chord = spacing_m * (1.0 + slack)
    grown = grow_chain(candidates_m, n, spacing_m, max_chord, max_gap, start_m, start_tolerance_m, conflicts)
    if grown is None:
        return None
    assign, last, last_k = grown
    if end_m is not None and last_k < n - 1 and np.linalg.norm(end_m - last) > max_chord * (n - 1 - last_k):
        return None
    if n - 1 - last_k > max_gap + (0 if end_m is None else 1):
        return None
    return assign


def order_globally(candidates_m: np.ndarray, n: int, spacing_m: float, slack: float, max_gap: int, start_m: np.ndarray,
                   end_m: np.ndarray, tolerance_m: float, conflicts=None) -> np.ndarray | None:
    """Order candidate points (K, 3) from `start_m` (gripper 0) to `end_m` (gripper 1) as one chain of n markers:
    (n,) candidate index per marker or −1 (hidden); None if no chain links the grippers.

    Dynamic programming over the whole chain (not grown greedily from one end): every marker takes a candidate or is
    skipped (at most `max_gap` in a row), neighbours k' < k are at most s(1 + slack)(k − k') apart and at least 0.3 s,
    the cost is Σ |chord − s·(k − k')| / s + 0.5 per skipped marker; the end markers are a candidate within
    `tolerance_m` of their gripper or hidden in it (at the gripper). Both grippers constrain the chain at once, so a
    wrong turn grown from one end cannot survive (it must still reach the other end with the right count).
    conflicts(i) → candidates sharing a detection with i: of two such markers on the chain the costlier is hidden.
    """
    pts = np.asarray(candidates_m, dtype=np.float64).reshape(-1, 3)
    k_c = len(pts)
    nodes = np.vstack([pts, np.asarray(start_m, float)[None], np.asarray(end_m, float)[None]])  # + virtual ends
    g0, g1 = k_c, k_c + 1
    dist = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)
    s = spacing_m
    inf = np.inf
    best = np.full((n, k_c + 2), inf)
    back = np.full((n, k_c + 2, 2), -1)
    near0 = np.linalg.norm(pts - start_m, axis=1) <= tolerance_m
    best[0, :k_c][near0] = 0.0
    best[0, g0] = 0.0
    near1 = np.linalg.norm(pts - end_m, axis=1) <= tolerance_m
    for k in range(1, n):
        allowed = np.zeros(k_c + 2, dtype=bool)
        if k < n - 1:
            allowed[:k_c] = True
        else:
            allowed[:k_c] = near1
            allowed[g1] = True
        for m in range(1, max_gap + 2):
            kp = k - m
            if kp < 0:
                break
            prev = best[kp]
            if not np.isfinite(prev).any():
                continue
            ok = (dist <= s * (1.0 + slack) * m) & (dist >= 0.3 * s)
            edge = np.where(ok, np.abs(dist - s * m) / s, inf) + 0.5 * (m - 1)
            total = prev[:, None] + edge  # (from, to)
            arg = np.argmin(total, axis=0)
            val = total[arg, np.arange(k_c + 2)]
            better = allowed & (val < best[k])
            best[k][better] = val[better]
            back[k][better, 0] = kp
            back[k][better, 1] = arg[better]
    end_state = int(np.argmin(best[n - 1]))
    if not np.isfinite(best[n - 1, end_state]):
        return None
    assign = np.full(n, -1)
    k, c = n - 1, end_state
    while k >= 0 and c >= 0:
        if c < k_c:
            assign[k] = c
        kp, cp = back[k, c]
        if k == 0:
            break
        k, c = int(kp), int(cp)
    if conflicts is not None:  # a detection used twice (two non-neighbouring markers): keep neither rather than guess
        used = np.nonzero(assign >= 0)[0]
        for a in used:
            for b in used:
                if a < b and assign[a] >= 0 and assign[b] >= 0 and assign[b] in set(np.asarray(conflicts(assign[a])).tolist()):
                    assign[a] = assign[b] = -1
    return assign


class ChainState:
    """Positions (N, 3), per-frame velocities and hidden-frame counts of the marker chain; fill-in and prediction."""

    def __init__(self, cfg: MultiViewTrackingConfig, spacing_m: float) -> None:
        self.cfg = cfg
        self.n = cfg.n_markers
        self.spacing_m = float(spacing_m)
        self.reset()

    def reset(self) -> None:
        self.pos: np.ndarray | None = None
        self.vel = np.zeros((self.n, 3))
        self.hidden_for = np.zeros(self.n, dtype=int)
        self.lost_frames = 0

    @property
    def tracking(self) -> bool:
        return self.pos is not None and self.lost_frames == 0

    def predicted(self) -> np.ndarray:
        """(N, 3) where the markers are expected this frame (constant velocity)."""
        return self.pos + self.cfg.velocity_gain * self.vel

    def gates_m(self) -> np.ndarray:
        """(N,) gate radius per marker: base + speed share + growth while hidden, capped."""
        c = self.cfg
        g = c.gate_m + c.gate_speed_gain * np.linalg.norm(self.vel, axis=1) + c.gate_growth_m * self.hidden_for
        return np.minimum(g, c.gate_max_m)

    def fill(self, measured: np.ndarray, known: np.ndarray) -> np.ndarray:
        """Positions (N, 3): `measured` where `known`, hidden stretches filled between their known neighbours."""
        pos = np.array(measured, dtype=np.float64)
        prev = self.pos
        k = 0
        while k < self.n:
            if known[k]:
                k += 1
                continue
            a = k - 1
            b = k
            while b < self.n and not known[b]:
                b += 1
            hidden = np.arange(k, b)
            if a < 0 and b >= self.n:
                break  # nothing known: callers declare the frame lost
            if a < 0 or b >= self.n:  # an unanchored end stretch: continue rigidly with the nearest known marker
                ref = b if a < 0 else a
                if prev is not None:
                    pos[hidden] = prev[hidden] + (pos[ref] - prev[ref])
                else:
                    pos[hidden] = pos[ref]
            else:
                frac = (hidden - a) / (b - a)
                if prev is not None:
                    rot = _rotation_between(prev[b] - prev[a], pos[b] - pos[a])
                    moved = pos[a] + (prev[hidden] - prev[a]) @ rot.T
                    end = pos[a] + rot @ (prev[b] - prev[a])
                    pos[hidden] = moved + frac[:, None] * (pos[b] - end)
                else:
                    pos[hidden] = pos[a] + frac[:, None] * (pos[b] - pos[a])
            k = b
        return self._constrain(pos, known)

    def commit(self, pos: np.ndarray, measured: np.ndarray, known: np.ndarray) -> None:
        """Accept this frame's estimate: velocities of markers measured in 3D (two views) or at a gripper, decayed ones
        of the others; the hidden-frame count (which widens the gate) restarts for known markers (seen in a view)."""
        if self.pos is not None and self.lost_frames == 0:
            anchored = known.copy()
            anchored[1:-1] = False
            self.vel = np.where((measured | anchored)[:, None], pos - self.pos, self.vel * self.cfg.hidden_velocity_decay)
        else:
            self.vel = np.zeros((self.n, 3))
        self.hidden_for = np.where(known, 0, self.hidden_for + 1)
        self.pos = pos.copy()
        self.lost_frames = 0

    def lose(self) -> None:
        """A lost frame; after `max_lost_frames` in a row the chain is forgotten (re-ordered from the grippers)."""
        self.lost_frames += 1
        if self.lost_frames > self.cfg.max_lost_frames:
            self.reset()

    def _constrain(self, pos: np.ndarray, fixed: np.ndarray) -> np.ndarray:
        """Move free markers so every chord to a neighbour is ≤ the arc spacing (Gauss–Seidel sweeps)."""
        if fixed.all():
            return pos
        s = self.spacing_m
        pairs = [k for k in range(self.n - 1) if not (fixed[k] and fixed[k + 1])]
        for _ in range(10):
            moved = False
            for i in pairs + pairs[::-1]:
                d = pos[i + 1] - pos[i]
                length = float(np.linalg.norm(d))
                if length <= s * (1.0 + 1e-9) or length < 1e-12:
                    continue
                moved = True
                corr = (length - s) * d / length
                if fixed[i]:
                    pos[i + 1] -= corr
                elif fixed[i + 1]:
                    pos[i] += corr
                else:
                    pos[i] += 0.5 * corr
                    pos[i + 1] -= 0.5 * corr
            if not moved:
                break
        return pos

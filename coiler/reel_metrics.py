"""How well a fiber is wound onto a reel, from the rig's truth (evaluation only; no controller reads these).

From the fiber's centre line (the truth's nodes, densely resampled along the straight segments between them):

- gap: a point's distance to the reel's surface, fiber surface to reel surface, |xy − c| − R − r, less the stand-off
  of a straight segment touching the reel at its middle at that point (sqrt(rc² + x²) − rc, x from the segment's middle,
  rc = R + r): the gap of the smooth fiber the simulated straight segments stand for. A point counts as
  in contact when it lies within ``CONTACT_GAP_M`` of what it rests against: the reel (gap <= 1.5 mm), or, where
  another strand of the fiber lies between it and the reel at the same polar angle (a turn beneath, or the lead the
  second turn crosses), that strand (gap − the strand's gap − 2 r <= 1.5 mm). In the plane of the table (x, y).
- the wrapped arc runs from the first point in contact to the last one; the wrap angle is how far the fiber turns about
  the reel's axis along it (the unwrapped polar angle, absolute); the contact fraction is the share of its arc length
  in contact.
- the bend radius at an inner node is that of the circle through the node and its neighbours' directions, l / (2 sin(φ/2))
  for segments of length l meeting at the angle φ (exact for nodes on a circle); the smallest over the fiber and over
  the trial's ticks.
- overstretch: the fiber's largest joint gap (the force-limited gripper clamp's error: a fiber pulled taut around the
  reel trails the gripper) above ``OVERSTRETCH_M``.

Success (`ReelMonitor.summary`): the wrap angle within ``WRAP_TOLERANCE_RAD`` of the target and the contact fraction at
least ``CONTACT_FRACTION_MIN``, both held for the task's ``hold_s`` before its time limit; the bend radius never below
the fiber's minimum; no overstretch; no protective stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coiler.core.reel import ReelConfig

CONTACT_GAP_M = 0.0015  # a point of the wrapped arc within 1.5 mm of the surface (or of the turn beneath) is in contact
CONTACT_FRACTION_MIN = 0.90
WRAP_TOLERANCE_RAD = math.radians(10.0)
OVERSTRETCH_M = 0.002  # the gripper clamp trailing its point by more than this: the fiber is pulled beyond its length
RESAMPLE_STEP_M = 0.001


@dataclass(frozen=True)
class WrapState:
    """The winding at one instant: wrap angle (rad, >= 0), contact fraction of the wrapped arc (0..1; 0 without one),
    the wrapped arc's length (m) and the fiber's smallest bend radius (m)."""

    wrap_rad: float
    contact_fraction: float
    wrapped_length_m: float
    min_bend_radius_m: float


def dense_centre_line(nodes_m: np.ndarray, step_m: float = RESAMPLE_STEP_M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (M, 3) every ~``step_m`` along the polyline ``nodes_m`` (its nodes included), their arc lengths (M,) and
    their distances from the middle of their segment (M,)."""
    nodes = np.asarray(nodes_m, dtype=float)
    pts, s, mid = [nodes[:1]], [np.zeros(1)], [np.zeros(1)]
    s0 = 0.0
    for a, b in zip(nodes[:-1], nodes[1:]):
        length = float(np.linalg.norm(b - a))
        n = max(1, int(math.ceil(length / step_m)))
        t = np.arange(1, n + 1) / n
        pts.append(a + t[:, None] * (b - a))
        s.append(s0 + t * length)
        mid.append(np.abs(t - 0.5) * length)
        s0 += length
    if len(nodes) > 1:
        mid[0] = np.array([0.5 * float(np.linalg.norm(nodes[1] - nodes[0]))])
    return np.vstack(pts), np.concatenate(s), np.concatenate(mid)


def min_bend_radius_m(nodes_m: np.ndarray) -> float:
    """The smallest bend radius (m) at the inner nodes of a polyline: l / (2 sin(φ/2)), l the mean of the two segment
    lengths, φ the angle between them (inf for a straight polyline)."""
    d = np.diff(np.asarray(nodes_m, dtype=float), axis=0)
    length = np.linalg.norm(d, axis=1)
    if len(d) < 2:
        return math.inf
    u = d / length[:, None]
    cos = np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0)
    half = 0.5 * np.arccos(cos)
    ell = 0.5 * (length[:-1] + length[1:])
    with np.errstate(divide="ignore"):
        radius = np.where(half > 1e-12, ell / (2.0 * np.sin(half)), np.inf)
    return float(radius.min())


def _gap_beneath(theta: np.ndarray, gap: np.ndarray, s: np.ndarray, bin_rad: float = math.radians(2.0),
                 pass_break_m: float = 0.005) -> np.ndarray:
    """Per point, the gap of the fiber strand just beneath it (nearer the reel's axis, at the same polar angle), or
    NaN with none: the points of one angular bin split into passes of the fiber where their arc length jumps."""
    out = np.full(len(gap), np.nan)
    key = np.floor(np.mod(theta, 2.0 * math.pi) / bin_rad).astype(int)
    order = np.lexsort((s, key))
    k_sorted = key[order]
    starts = np.flatnonzero(np.r_[True, k_sorted[1:] != k_sorted[:-1]])
    ends = np.r_[starts[1:], len(order)]
    for a, b in zip(starts, ends):
        idx = order[a:b]
        if len(idx) < 2:
            continue
        cut = np.flatnonzero(np.diff(s[idx]) > pass_break_m) + 1
        passes = np.split(idx, cut)
        if len(passes) < 2:
            continue
        low = np.array([gap[q].min() for q in passes])
        for q, g in zip(passes, low):
            under = low[low < g]
            if under.size:
                out[q] = under.max()
    return out


def wrap_state(nodes_m: np.ndarray, reel: ReelConfig, fiber_radius_m: float,
               contact_gap_m: float = CONTACT_GAP_M) -> WrapState:
    """The winding of the fiber whose centre-line nodes are ``nodes_m`` (S+1, 3) around ``reel`` (module docstring)."""
    pts, s, x = dense_centre_line(nodes_m)
    rel = pts[:, :2] - reel.center
    rc = reel.radius_m + fiber_radius_m
    # the smooth centre line the straight segments stand for: a segment touching the reel at its middle stands off by
    # sqrt(rc² + x²) − rc at x from its middle (1.6 mm at the ends of the 1.0 m fiber's 3.2 cm segments on an 8 cm reel)
    gap = np.linalg.norm(rel, axis=1) - rc - (np.sqrt(rc * rc + x * x) - rc)
    theta = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    bend = min_bend_radius_m(nodes_m)
    beneath = _gap_beneath(theta, gap, s)
    # on the reel, or on the strand beneath (one diameter further out than it)
    contact = np.where(np.isnan(beneath), gap, gap - beneath - 2.0 * fiber_radius_m) <= contact_gap_m
    idx = np.flatnonzero(contact)
    if idx.size == 0:
        return WrapState(0.0, 0.0, 0.0, bend)
    a, b = int(idx[0]), int(idx[-1])
    wrapped = float(s[b] - s[a])
    if wrapped <= 0.0:
        return WrapState(0.0, 0.0, 0.0, bend)
    ds = np.diff(s[a:b + 1])
    both = contact[a:b] & contact[a + 1:b + 1]  # a piece counts where both its ends are in contact
    fraction = float(ds[both].sum() / wrapped)
    return WrapState(float(abs(theta[b] - theta[a])), fraction, wrapped, bend)


@dataclass
class ReelSample:
    time_s: float
    state: WrapState
    clamp_gap_m: float


class ReelMonitor:
    """Samples the winding once a tick from the rig's truth (`sample`), and judges the trial (`summary`)."""

    def __init__(self, reel: ReelConfig, fiber_radius_m: float, wrap_target_rad: float, min_bend_radius_m: float) -> None:
        self.reel, self.fiber_radius_m = reel, fiber_radius_m
        self.wrap_target_rad, self.min_bend_radius_m = wrap_target_rad, min_bend_radius_m
        self.samples: list[ReelSample] = []

    def sample(self, time_s: float, nodes_m: np.ndarray, clamp_gap_m: float) -> WrapState:
        state = wrap_state(nodes_m, self.reel, self.fiber_radius_m)
        self.samples.append(ReelSample(float(time_s), state, float(clamp_gap_m)))
        return state

    def summary(self, hold_s: float, time_limit_s: float, stopped: bool) -> dict:
        """The reel keys of a trial's summary and its verdict: ``success`` and ``reason`` by the reel rule."""
        if not self.samples:
            return {"reel": None, "success": False, "reason": "no ticks"}
        t = np.array([x.time_s for x in self.samples])
        wrap = np.array([x.state.wrap_rad for x in self.samples])
        frac = np.array([x.state.contact_fraction for x in self.samples])
        bend = min(x.state.min_bend_radius_m for x in self.samples)
        stretch = max(x.clamp_gap_m for x in self.samples)
        err = np.abs(wrap - self.wrap_target_rad)
        good = (err <= WRAP_TOLERANCE_RAD) & (frac >= CONTACT_FRACTION_MIN)
        held_at = _held_since(t, good, hold_s, time_limit_s)
        tail = t >= t[-1] - 1.0
        violated = bool(bend < self.min_bend_radius_m)
        over = bool(stretch > OVERSTRETCH_M)
        reasons = []
        if held_at is None:
            reasons.append(f"wrap within {math.degrees(WRAP_TOLERANCE_RAD):.0f} deg of the target with contact >= "
                           f"{CONTACT_FRACTION_MIN:.0%} not held {hold_s:g} s")
        if violated:
            reasons.append(f"bent to {bend * 1e3:.1f} mm, below the minimum bend radius {self.min_bend_radius_m * 1e3:.1f} mm")
        if over:
            reasons.append(f"overstretched: the gripper clamp trailed by {stretch * 1e3:.1f} mm")
        if stopped:
            reasons.append("protective stop")
        reel = {
            "wrap_target_deg": math.degrees(self.wrap_target_rad),
            "wrap_final_deg": math.degrees(float(wrap[-1])),
            "wrap_error_deg": math.degrees(float(err[tail].mean())),
            "contact_fraction_final": float(frac[-1]),
            "contact_fraction_tail_mean": float(frac[tail].mean()),
            "min_bend_radius_mm": bend * 1e3,
            "min_bend_radius_limit_mm": self.min_bend_radius_m * 1e3,
            "bend_radius_violation": violated,
            "overstretch_mm_max": stretch * 1e3,
            "overstretched": over,
            "wrap_time_s": held_at,
        }
        return {"reel": reel, "success": not reasons, "reason": "; ".join(reasons) if reasons else "success"}


def _held_since(t: np.ndarray, good: np.ndarray, hold_s: float, limit_s: float) -> float | None:
    """The first time from which ``good`` held for ``hold_s`` (ending by ``limit_s``), or None."""
    start = None
    for ti, ok in zip(t, good):
        if not ok:
            start = None
            continue
        if start is None:
            start = ti
        if ti - start >= hold_s - 1e-9 and ti <= limit_s + 1e-9:
            return float(start)
    return None

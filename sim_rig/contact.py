"""Self-contact measure of a fiber centre line: the clearance between non-adjacent segments.

`self_clearance_m(nodes, diameter)` = min over segment pairs (i, j), |i − j| ≥ 2, of the distance between their axes
minus the fiber diameter: > 0 the fiber is clear of itself, 0 two strands touch, < 0 they interpenetrate by that much
(−diameter: the axes cross, the fiber passes through itself). Adjacent segments share a joint and are excluded.
"""

from __future__ import annotations

import numpy as np


def segment_distances_m(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """(P,) closest distances between segments [a0, a1] and [b0, b1] (each (P, 3)).

    The standard clamped closest-point solution (minimise |a0 + s u − b0 − t v|² over s, t in [0, 1]), vectorised;
    parallel pairs fall back to s = 0.
    """
    u, v, w = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("ij,ij->i", u, u)
    b = np.einsum("ij,ij->i", u, v)
    c = np.einsum("ij,ij->i", v, v)
    d = np.einsum("ij,ij->i", u, w)
    e = np.einsum("ij,ij->i", v, w)
    den = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-18 * a * c, (b * e - c * d) / den, 0.0)
    s = np.clip(s, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(c > 0.0, (b * s + e) / c, 0.0)
    t = np.clip(t, 0.0, 1.0)
    # re-clamp s for the clamped t
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(a > 0.0, np.clip((b * t - d) / a, 0.0, 1.0), 0.0)
    diff = w + s[:, None] * u - t[:, None] * v
    return np.linalg.norm(diff, axis=1)


def self_clearance_m(nodes_m: np.ndarray, diameter_m: float) -> float:
    """Min axis distance between non-adjacent segments of the polyline ``nodes_m`` (S+1, 3), minus ``diameter_m`` (m).

    +inf for fewer than three segments (no non-adjacent pair).
    """
    nodes = np.asarray(nodes_m, dtype=float)
    n_seg = len(nodes) - 1
    i, j = np.triu_indices(n_seg, k=2)
    if i.size == 0:
        return float("inf")
    dist = segment_distances_m(nodes[i], nodes[i + 1], nodes[j], nodes[j + 1])
    return float(dist.min()) - float(diameter_m)

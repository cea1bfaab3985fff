"""Ordering markers by growing a chain from a known end: the planar tracker's and the 3D sensor's start-up.

From the start point (the planar cell's clip, the two-arm cell's gripper 0) the chain takes, marker by marker, the
unused candidate point at about the arc spacing s from the last one (within s(1 + slack) per marker index skipped and
at least 0.3 s), preferring the straightest continuation and the fewest skipped markers (at most ``max_gap`` hidden
ones in a row). Works in any dimension (points (K, D)).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def grow_chain(points: np.ndarray, n: int, spacing_m: float, max_chord_m: float, max_gap: int, start_m: np.ndarray,
               start_tolerance_m: float, conflicts: Callable[[int], np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(assign (n,) candidate index per marker or −1, the last point placed, its marker index); None without points.

    Marker 0 is the candidate nearest ``start_m`` if within ``start_tolerance_m`` (else it stays −1 and the chain grows
    from ``start_m``). conflicts(j) → candidates that cannot be used once j is (e.g. they share a detection).
    """
    pts = np.asarray(points, dtype=np.float64)
    assign = np.full(n, -1)
    usable = np.ones(len(pts), dtype=bool)
    if len(pts) == 0:
        return None

    def take(k: int, j: int) -> None:
        assign[k] = j
        usable[j] = False
        if conflicts is not None:
            usable[conflicts(j)] = False

    d0 = np.linalg.norm(pts - start_m, axis=1)
    j0 = int(np.argmin(d0))
    last, last_k = np.asarray(start_m, dtype=np.float64), 0
    if d0[j0] <= start_tolerance_m:
        take(0, j0)
        last = pts[j0]
    direction = None
    k = 1
    while k < n:
        best, best_cost, best_step = -1, np.inf, 0
        d = np.linalg.norm(pts - last, axis=1)
        for step in range(1, max_gap + 2):
            kk = k - 1 + step
            if kk >= n:
                break
            expected = spacing_m * (kk - last_k)
            cand = np.nonzero(usable & (d <= max_chord_m * (kk - last_k)) & (d >= 0.3 * spacing_m))[0]
            for j in cand:
                cost = abs(d[j] - expected) / spacing_m
                if direction is not None:
                    cost += 0.5 * (1.0 - float(np.dot((pts[j] - last) / d[j], direction)))
                cost += 0.5 * (step - 1)
                if cost < best_cost:
                    best, best_cost, best_step = int(j), cost, step
            if best >= 0:
                break
        if best < 0:
            break
        kk = k - 1 + best_step
        take(kk, best)
        direction = (pts[best] - last) / max(np.linalg.norm(pts[best] - last), 1e-9)
        last, last_k = pts[best], kk
        k = kk + 1
    return assign, last, last_k

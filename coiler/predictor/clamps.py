"""The clamps' tangents for the physics residual: each clamped end's orientation as a boundary condition.

A gripper holds the fiber's end rigidly, so the fiber's tangent at the clamp is a fixed direction c in the tool frame
and t(t) = R_tool(t)·c in the table frame (R_tool from the recorded ``gripper_pose`` quaternion); a fixed end (the
planar cell's clip) has one constant tangent. c is not read from the simulator: it is estimated from the dataset's
perceived keypoints as the mean over its samples of R_toolᵀ·t̂, with t̂ the one-sided second-order tangent
(−3x₀ + 4x₁ − x₂)/|…| at the end (its curvature bias averages out over the data's many shapes), then normalised —
what a real cell would measure once from its own recordings. Both ends of a two-arm recording are clamped; an end
that is neither fixed nor driven at the end node stays free (`coiler.predictor.physics_loss.ClampTangents`).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from coiler.predictor.dataset import DatasetMeta, FiberDataset
from coiler.predictor.physics_loss import ClampTangents


def _end_tangent(x: np.ndarray, end: int) -> np.ndarray:
    """One-sided second-order unit tangent (…, d) at node 0 (end 0) or N−1 (end 1), along increasing node index."""
    if end == 0:
        t = -3.0 * x[..., 0, :] + 4.0 * x[..., 1, :] - x[..., 2, :]
    else:
        t = 3.0 * x[..., -1, :] - 4.0 * x[..., -2, :] + x[..., -3, :]
    return t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)


def _lift(t: np.ndarray) -> np.ndarray:
    """Planar tangents (…, 2) as table-frame 3-vectors (…, 3); 3D ones unchanged."""
    if t.shape[-1] == 3:
        return t
    return np.concatenate([t, np.zeros(t.shape[:-1] + (1,))], axis=-1)


def clamped_ends(meta: DatasetMeta) -> dict[int, int | None]:
    """{end (0: node 0, 1: node N−1): the control group whose tool holds it, or None for a fixed end}."""
    out: dict[int, int | None] = {}
    for end, node in ((0, 0), (1, meta.N - 1)):
        groups = [g for g, grp in enumerate(meta.control_layout) if int(grp["node"]) == node]
        if groups:
            out[end] = groups[0]
        elif node in meta.fixed_nodes:
            out[end] = None
    return out


def tool_frame_tangents(ds: FiberDataset, names: list[str]) -> dict[int, np.ndarray]:
    """{end: c (3,)}: each clamped end's tangent in its tool frame (a fixed end: in the table frame), from the named
    trajectories' perceived keypoints (module docstring)."""
    ends = clamped_ends(ds.meta)
    sums = {end: np.zeros(3) for end in ends}
    for name in names:
        tr = ds.trajectories[name]
        for end, group in ends.items():
            t = _lift(_end_tangent(np.asarray(tr.keypoints_m, float), end))  # (T, 3)
            if group is not None:
                R = Rotation.from_quat(tr.gripper_pose[:, group, 3:7]).as_matrix()  # (T, 3, 3) tool -> table
                t = np.einsum("tji,tj->ti", R, t)  # Rᵀ t
            sums[end] += t.sum(axis=0)
    return {end: s / max(np.linalg.norm(s), 1e-12) for end, s in sums.items()}


def clamp_tangents(meta: DatasetMeta, c_tool: dict[int, np.ndarray], gripper_pose: np.ndarray) -> ClampTangents:
    """Table-frame unit tangents (B, S, d) of the clamped ends from tool poses gripper_pose (B, S, G, 7)."""
    B, S = gripper_pose.shape[:2]
    out: dict[int, torch.Tensor] = {}
    for end, group in clamped_ends(meta).items():
        if end not in c_tool:
            continue
        if group is None:
            t = np.broadcast_to(c_tool[end], (B, S, 3))
        else:
            R = Rotation.from_quat(gripper_pose[:, :, group, 3:7].reshape(-1, 4)).as_matrix().reshape(B, S, 3, 3)
            t = R @ c_tool[end]
        t = np.asarray(t)[..., :meta.d]
        t = t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
        out[end] = torch.as_tensor(t, dtype=torch.float64)
    return ClampTangents(start=out.get(0), end=out.get(1))

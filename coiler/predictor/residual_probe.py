"""The physics residual per node on a dataset's true motion, without and with the clamps' boundary conditions.

`python -m coiler.predictor.residual_probe --data FILE.h5 [--config dual] [--json]`: for every window of the split,
the rollout residual (`physics_loss_rollout`'s form: the incremental rod balance at t+2..t+R) of the *true* keypoints
(the rig's truth stands in for a perfect prediction), averaged per node as mean ‖R/ρAg‖², with no model-error
allowance and (``*_allowance``) with the config's ``tolerance_rho_a_g`` (what the training's term charges). ``free_ends`` drops the rows next to the ends (the residual before the clamp conditions), ``clamped`` adds
them with the recorded tool orientations as boundary conditions (`coiler.predictor.clamps`). A residual that is large
where the true motion has it is the prior's own model error: the physics term would push predictions away from the
truth there. Evaluation only: the truth is read from the dataset, never by a controller.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np
import torch

from coiler.core.config import config_root, load
from coiler.core.errors import CoilerError
from coiler.predictor.clamps import clamp_tangents, tool_frame_tangents
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, windows
from coiler.predictor.physics_loss import G_M_S2, residual_rows, rod_residual_incremental
from coiler.predictor.train import rod_params
from coiler.report import emit


def per_node_residual(data: str, config: str = "dual", split: str = "val", rollout_steps: int = 3,
                      max_windows: int = 2000) -> dict:
    """{"free_ends": {node: mean ‖R/ρAg‖²}, "clamped": {...}, ...} on the true motion of ``split``."""
    ds = read_dataset(data)
    cfg = load(PredictorConfig, config_root() / "predictor" / f"{config}.yaml")
    rod_cfg = rod_params(ds.meta, cfg)
    names = ds.names(split) or ds.names("train")
    m = 2
    win = windows(ds, names, m, horizon=rollout_steps)
    idx = np.linspace(0, len(win) - 1, min(max_windows, len(win))).astype(int)
    # as physics_loss_rollout: x(t−1), x(t), x(t+1..t+R), here all true; tangents at the same instants (poses from t − m)
    seq = torch.as_tensor(np.concatenate([_true_history(ds, names, m, rollout_steps)[idx][:, -2:],
                                          np.asarray(win.future_true)[idx]], axis=1), dtype=torch.float64)
    c_tool = tool_frame_tangents(ds, ds.names("train") or names)
    tang = clamp_tangents(ds.meta, c_tool, np.asarray(win.gripper_pose)[idx][:, m - 1:m + 1 + rollout_steps])
    scale = rod_cfg.mass_per_length_kg_m * G_M_S2
    out = {}
    zero = dataclasses.replace(rod_cfg, tolerance_rho_a_g=0.0, clamp_tolerance_rho_a_g=None)
    cases = [(f"{lab}{suffix}", cl, r) for suffix, r in (("", zero), ("_allowance", rod_cfg))
             for lab, cl in (("free_ends", False), ("clamped", True))]
    for label, clamped, rod in cases:
        rows = residual_rows(ds.meta.N, tang if clamped else None)
        acc = np.zeros(rows[1] - rows[0] + 1)
        count = 0
        for k in range(3, seq.shape[1]):  # x_now = seq[k − 1] is t+1 or later, as in the training's rollout form
            res = rod_residual_incremental(seq[:, k - 3], seq[:, k - 2], seq[:, k - 1], seq[:, k], ds.meta.dt_s, rod,
                                           clamps_now=tang.at(k - 1) if clamped else None,
                                           clamps_next=tang.at(k) if clamped else None)
            acc += ((res.transverse / scale) ** 2).sum(-1).mean(0).numpy()
            count += 1
        out[label] = {str(rows[0] + i): round(float(v / count), 4) for i, v in enumerate(acc)}
    return {"data": str(data), "split": split, "windows": int(len(idx)), "rollout_steps": rollout_steps,
            "clamp_tangents_tool_frame": {str(k): np.round(v, 4).tolist() for k, v in c_tool.items()},
            "residual_rho_a_g_sq_per_node": out}


def _true_history(ds, names: list[str], m: int, horizon: int) -> np.ndarray:
    """(S, m+1, N, d) true keypoints X(t−m..t) of the same windows as `windows` (same order)."""
    hs = []
    for name in names:
        tr = ds.trajectories[name]
        T = tr.keypoints_true_m.shape[0]
        for t in range(m, T - horizon):
            hs.append(tr.keypoints_true_m[t - m:t + 1])
    return np.stack(hs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m coiler.predictor.residual_probe", description=__doc__.split("\n")[0])
    parser.add_argument("--data", required=True, help="a dataset (.h5) with true keypoints and gripper poses")
    parser.add_argument("--config", default="dual", help="predictor config name in configs/predictor (its physics parameters)")
    parser.add_argument("--split", default="val", choices=["train", "val", "test"])
    parser.add_argument("--rollout-steps", type=int, default=4, help="R: the residual at t+2..t+R (>= 3)")
    parser.add_argument("--max-windows", type=int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        result = per_node_residual(args.data, args.config, args.split, args.rollout_steps, args.max_windows)
    except CoilerError as err:
        print(f"residual_probe: {err}", file=sys.stderr)
        return 2
    emit(result, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

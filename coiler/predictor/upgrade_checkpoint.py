"""Convert a version-1 training checkpoint (a full pickle) into the plain-data version 2 that coiler loads.

``python -m coiler.predictor.upgrade_checkpoint OLD.ckpt NEW.ckpt``. Version 1 could hold numpy scalars, which
``torch.load(weights_only=True)`` refuses; reading it needs the unsafe pickle loader, which runs whatever code the file
carries — so run this only on checkpoints you wrote yourself.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coiler.core.config import validate
from coiler.core.errors import DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import DatasetMeta


def upgrade(old: Path, new: Path) -> Path:
    import torch

    from coiler.predictor.train import CHECKPOINT_FORMAT, build_model, save_checkpoint

    blob = torch.load(old, map_location="cpu", weights_only=False)  # trusted by the caller, see the module docstring
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT or "meta" not in blob:
        raise DataError(f"{old}: not a version-1 {CHECKPOINT_FORMAT} file")
    m = dict(blob["meta"])
    for key in ("fixed_nodes", "control_layout", "control_names"):
        m[key] = tuple(m[key])
    meta = DatasetMeta(**m)
    cfg = validate(PredictorConfig, blob["config"], f"{old} (config)")
    model = build_model(meta, cfg)
    model.load_state_dict(blob["state_dict"])
    save_checkpoint(new, model, meta, cfg, dict(blob["info"]))
    return new


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m coiler.predictor.upgrade_checkpoint", description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="version-1 checkpoint you wrote yourself")
    parser.add_argument("new", type=Path, help="output (version 2, plain data)")
    args = parser.parse_args(argv)
    print(f"wrote {upgrade(args.old, args.new)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

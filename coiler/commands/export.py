"""`coiler export`: a training checkpoint → one self-contained TorchScript file (+ a torch.export .pt2).

Into a models folder that has a manifest.json (the shipped coiler/models, a ``--models DIR``), the new files' entries
are written into it (others kept as they are): loading checks a file against its folder's manifest, so a file the
manifest does not know, or knows with another sha256, would be refused right after it was written."""

from __future__ import annotations

import argparse

from coiler.core.checks import in_file, out_file
from coiler.predictor.manifest import MANIFEST_NAME, write_manifest_entry


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=in_file, required=True, help="a .ckpt written by `coiler train`")
    parser.add_argument("--out", type=out_file(".pt"), required=True, help="output TorchScript file (.pt); the .pt2 goes beside it")
    parser.add_argument("--no-pt2", action="store_true", help="skip the torch.export artefact")


def run(args: argparse.Namespace) -> dict:
    from coiler.predictor.export import export_pt2, export_torchscript, load_predictor, make_metadata
    from coiler.predictor.train import load_checkpoint

    model, meta, cfg, info = load_checkpoint(args.checkpoint)
    md = make_metadata(model, meta, cfg.model_dump(), info)
    pt = export_torchscript(model, md, args.out)
    written = [pt]
    out = {"torchscript": str(pt), "bytes": pt.stat().st_size, "N": md["N"], "d": md["d"], "m": md["m"], "n_u": md["n_u"],
           "dt_s": md["dt_s"], "n_parameters": md["n_parameters"], "physics_loss": md["physics_loss"]}
    if not args.no_pt2:
        pt2 = export_pt2(model, md, args.out.with_suffix(".pt2"))
        out["pt2"] = str(pt2)
        out["pt2_bytes"] = pt2.stat().st_size
        written.append(pt2)
    if (pt.parent / MANIFEST_NAME).is_file():
        for path in written:
            write_manifest_entry(path)
        out["manifest"] = str(pt.parent / MANIFEST_NAME)
    load_predictor(pt, expect_N=md["N"], expect_d=md["d"], expect_dt_s=md["dt_s"])  # read-back check
    return out

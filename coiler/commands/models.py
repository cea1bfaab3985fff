"""`coiler models list [--models DIR] [--json]`: the model files a folder's manifest offers, and what each fits.

The table goes to stdout (one row per file: variant, cell, fiber length, material, N/d/n_u/dt, the first characters of
the sha256); with ``--json`` it goes to stderr and the manifest's entries are the last stdout line. Which file a controller picks for a task
is `coiler.predictor.manifest.select`: same cell and variant, fiber length within 5 %.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coiler.core.errors import DataError
from coiler.predictor.manifest import MANIFEST_NAME, entry_cell, read_manifest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="models_command", metavar="<action>")
    sub.required = True
    ls = sub.add_parser("list", help="list the models of a folder's manifest.json", description="list the models of a folder's manifest.json")
    ls.add_argument("--models", type=Path, default=None, help="a models folder with its manifest.json (default: the shipped coiler/models)")
    ls.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _fmt(v, spec: str = "") -> str:
    return "-" if v is None else format(v, spec)


def format_table(entries: list[dict]) -> str:
    head = ("file", "variant", "cell", "length m", "E GPa", "rho kg/m3", "diam mm", "N", "d", "n_u", "dt s", "sha256")
    rows = []
    for e in entries:
        mat = e.get("material") or {}
        E = mat.get("youngs_modulus_pa")
        dia = mat.get("diameter_m")
        rows.append((str(e.get("name")), str(e.get("variant") or "-"), str(entry_cell(e) or "-"), _fmt(e.get("length_m"), ".2f"),
                     "-" if E is None else f"{E / 1e9:.3g}", _fmt(mat.get("density_kg_m3"), ".0f"),
                     "-" if dia is None else f"{dia * 1e3:.3g}", _fmt(e.get("N")), _fmt(e.get("d")), _fmt(e.get("n_u")),
                     _fmt(e.get("dt_s")), str(e.get("sha256") or "")[:12]))
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [head, *rows])


def run(args: argparse.Namespace) -> dict | None:
    from coiler.predictor.export import MODELS_DIR

    folder = Path(args.models) if args.models is not None else MODELS_DIR
    if not folder.is_dir():
        raise DataError(f"--models {folder}: not a folder")
    entries = read_manifest(folder)
    if entries is None:
        raise DataError(f"{folder}: no {MANIFEST_NAME} (write one with `python -m coiler.predictor.manifest --folder {folder}`)")
    models = list(entries.values())
    out = sys.stderr if args.json else sys.stdout  # the table is the output; with --json it moves to stderr
    print(f"{folder / MANIFEST_NAME}: {len(models)} model files", file=out)
    print(format_table(models), file=out)
    if not args.json:
        return None
    return {"models_dir": str(folder), "n_models": len(models), "models": models}

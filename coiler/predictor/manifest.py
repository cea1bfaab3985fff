"""The models manifest: what each model file is, what it fits, and its sha256, in ``<folder>/manifest.json``.

A TorchScript file is code (loading it runs its graph), an .npz is data; either way coiler only loads a file of a
folder that holds a ``manifest.json`` if its sha256 matches the manifest's entry (`verify`), so a shipped model that
was altered or corrupted is refused with one line instead of being run. A file given by the user from elsewhere
(``--model PATH``) has no manifest next to it and is trusted by the user.

The manifest is also how a model is *chosen* (`select`): by the cell it was trained for (``cell``: the task's
dimension and how the gripper drives the fiber, e.g. "planar_one_arm"), the fiber length (within 5 %) and the
variant a controller needs — not by the fiber's name, so a new fiber file of a shipped length runs on the shipped
models as it is, and ``--models DIR`` (a folder with its own manifest) offers one's own models the same way.

Format (JSON, ``format`` = "coiler-model-manifest", ``format_version`` = 2)::

    {"format": ..., "format_version": 2, "models": [
        {"name": "pignn_fiber_0p6.pt", "kind": "torchscript" | "pt2" | "fkm", "variant": "pignn" | "no_physics" | "structured" | "fkm",
         "cell": "planar_one_arm", "fiber": "fiber_0p6" (the training fiber's name), "fiber_family": "fiber" (that
         name without its length tag), "length_m": 0.6,
         "material": {"youngs_modulus_pa": 2.5e9, "density_kg_m3": 1200.0, "diameter_m": 0.001},
         "N": 13, "d": 2, "n_u": 3, "dt_s": 0.1, "m": 2 (history; null for fkm), "dataset_sha256": "...",
         "sha256": "...", "bytes": 181234},
        ...]}

Version 2 added ``cell``, ``fiber_family``, ``material`` and ``dataset_sha256`` (version 1 had the rest). Readers
accept both and ignore fields they do not know; a version-1 entry's cell is derived from its d and n_u (`entry_cell`).
``name`` and ``sha256`` are what `verify` needs. (Re)write it after changing a model with ``python -m
coiler.predictor.manifest [--folder DIR]`` (``--check`` only compares).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import zipfile
from pathlib import Path

import numpy as np

from coiler.core.errors import DataError

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"  # the shipped models folder (coiler/models)
MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "coiler-model-manifest"
MANIFEST_VERSION = 2
READ_VERSIONS = (1, 2)
LENGTH_REL_TOL = 0.05  # a model fits a fiber whose length is within 5 % of its training fiber's
KINDS = {".pt": "torchscript", ".pt2": "pt2", ".npz": "fkm"}
VARIANTS = ("no_physics", "pignn", "structured", "fkm")  # file names are <variant>_<fiber>.<ext>


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _metadata(path: Path, kind: str) -> dict:
    """The metadata a model file carries (read from the archive / npz, without running any model code)."""
    if kind in ("torchscript", "pt2"):
        with zipfile.ZipFile(path) as z:
            name = next((n for n in z.namelist() if n.endswith("extra/metadata.json")), None)
            return json.loads(z.read(name)) if name else {}

    with np.load(path, allow_pickle=False) as z:
        return json.loads(str(z["metadata"]))


def cell_name(d: int | None, n_u: int | None, control_layout: list | None = None, N: int | None = None) -> str | None:
    """The robot cell a model (or task) is for, from its keypoint dimension, control inputs and control layout.

    "planar_one_arm": d = 2, one gripper driving the last keypoint with a planar twist (vx, vy, ωz);
    "dual_two_arm": d = 3, n_u = 12, the two-arm cell (arm 0's spatial twist, inputs 0..5, on keypoint 0; arm 1's,
    inputs 6..11, on keypoint N−1; kind ``spatial_twist``);
    "spatial_one_arm": d = 3, one gripper with the full twist (v, ω); "recorded_two_ends": every control group is a
    recorded marker's velocity (`coiler import`) and markers at both ends are driven (``recorded_markers`` if not);
    no task of the loop has these cells, so `coiler run` never selects such a model. Anything else gets a descriptive name
    (``d<d>_u<n_u>_<groups>arm``) so it never matches a cell it is not. None if d or n_u is unknown.
    A layout of None (an .npz of fit-fkm, which records no layout) means one gripper at the driven end.
    """
    if d is None or n_u is None:
        return None
    if control_layout is not None:
        groups = list(control_layout)
        if groups and all(g.get("kind") == "marker_velocity" for g in groups):  # real recordings (coiler import)
            nodes = {int(g.get("node", -1)) for g in groups}
            return "recorded_two_ends" if N is not None and {0, N - 1} <= nodes else "recorded_markers"
        if (d, n_u, len(groups)) == (3, 12, 2) and all(g.get("kind") == "spatial_twist" for g in groups) and (
                N is None or [int(g.get("node", -1)) for g in groups] == [0, N - 1]) and [
                sorted(g.get("inputs", [])) for g in groups] == [list(range(6)), list(range(6, 12))]:
            return "dual_two_arm"  # the two-arm cell: arm 0's spatial twist drives marker 0, arm 1's the last marker
        one_arm = (len(groups) == 1 and (N is None or int(groups[0].get("node", -1)) == N - 1)
                   and sorted(groups[0].get("inputs", [])) == list(range(n_u)))
        if not one_arm:
            return f"d{d}_u{n_u}_{len(groups)}arm"
    if (d, n_u) == (2, 3):
        return "planar_one_arm"
    if (d, n_u) == (3, 6):
        return "spatial_one_arm"
    return f"d{d}_u{n_u}_1arm"


def fiber_family(name: str) -> str:
    """A fiber's name without its length tag ("fiber_0p6" → "fiber", "untrained_0p8" → "untrained")."""
    return re.sub(r"_\d+p\d+$", "", name) or name


def entry_cell(entry: dict) -> str | None:
    """An entry's cell: its ``cell`` field, or (format version 1) derived from its d and n_u."""
    return entry.get("cell") or cell_name(entry.get("d"), entry.get("n_u"))


def metadata_variant(meta: dict) -> str | None:
    """A model file's variant from its metadata: ``variant`` if given (structured models), else pignn / no_physics from
    ``physics_loss``; None if neither is there."""
    if meta.get("variant"):
        return str(meta["variant"])
    if "physics_loss" in meta:
        return "pignn" if meta["physics_loss"] else "no_physics"
    return None


def describe(path: Path) -> dict:
    """The manifest entry of one model file."""
    path = Path(path)
    kind = KINDS[path.suffix]
    try:
        meta = _metadata(path, kind)
    except Exception:  # noqa: BLE001 — an unreadable archive still gets its sha256 entry, with unknown fields
        meta = {}
    variant = next((v for v in VARIANTS if path.stem.startswith(v + "_")), "")
    if kind != "fkm" and metadata_variant(meta) is not None:  # the weights say what they are, whatever the file is called
        variant = metadata_variant(meta)
    fiber = meta.get("fiber") or {}
    fiber_name = fiber.get("name", path.stem[len(variant) + 1:])
    return {"name": path.name, "kind": kind, "variant": variant,
            "cell": cell_name(meta.get("d"), meta.get("n_u"), meta.get("control_layout"), meta.get("N")),
            "fiber": fiber_name, "fiber_family": fiber_family(fiber_name), "length_m": fiber.get("length_m"),
            "material": {k: fiber.get(k) for k in ("youngs_modulus_pa", "density_kg_m3", "diameter_m")},
            "N": meta.get("N"), "d": meta.get("d"), "n_u": meta.get("n_u"), "dt_s": meta.get("dt_s"), "m": meta.get("m"),
            "dataset_sha256": meta.get("dataset_sha256", meta.get("data_sha256")),
            "sha256": file_sha256(path), "bytes": path.stat().st_size}


def build_manifest(folder: Path) -> dict:
    """The manifest of every model file (.pt, .pt2, .npz) in ``folder``, sorted by name."""
    files = sorted(p for p in Path(folder).iterdir() if p.suffix in KINDS and p.is_file())
    return {"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "models": [describe(p) for p in files]}


def write_manifest(folder: Path) -> Path:
    path = Path(folder) / MANIFEST_NAME
    path.write_text(json.dumps(build_manifest(folder), indent=1) + "\n", encoding="utf-8")
    return path


def read_manifest(folder: Path) -> dict | None:
    """The manifest of ``folder`` as {name: entry}, or None if the folder has none; a broken one is a `DataError`."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("format") != MANIFEST_FORMAT:
            raise ValueError("not a model manifest")
        entries = {str(e["name"]): e for e in doc["models"]}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise DataError(f"{path}: not a readable {MANIFEST_FORMAT} ({type(err).__name__})") from None
    if doc.get("format_version") not in READ_VERSIONS:
        raise DataError(f"{path}: {MANIFEST_FORMAT} format_version {doc.get('format_version')!r}, this coiler reads "
                        f"{', '.join(map(str, READ_VERSIONS))}")
    return entries


def offer(entry: dict) -> str:
    """One entry as a short phrase for error messages and tables: "pignn planar_one_arm 0.60 m (pignn_fiber_0p6.pt)"."""
    length = entry.get("length_m")
    length = f"{float(length):.2f} m" if isinstance(length, (int, float)) else "? m"
    return f"{entry.get('variant') or '?'} {entry_cell(entry) or '?'} {length} ({entry.get('name')})"


def select(folder: Path, cell: str, length_m: float, variant: str, kinds: tuple[str, ...], wanted_for: str = "") -> Path:
    """The model file of ``folder`` that fits: same cell, same variant, of one of ``kinds``, trained on a fiber whose
    length is within `LENGTH_REL_TOL` of ``length_m``; the closest length wins (then the name, so the choice is fixed).

    Nothing fits, or no manifest: one-line `DataError` naming what was wanted and what the manifest offers.
    """
    folder = Path(folder)
    entries = read_manifest(folder)
    if entries is None:
        raise DataError(f"{folder}: no {MANIFEST_NAME} (a models folder needs one: `python -m coiler.predictor.manifest "
                        f"--folder {folder}`)")
    fits = []
    for e in entries.values():
        length = e.get("length_m")
        if (e.get("variant") == variant and e.get("kind") in kinds and entry_cell(e) == cell
                and isinstance(length, (int, float)) and abs(float(length) - length_m) <= LENGTH_REL_TOL * length_m):
            fits.append((abs(float(length) - length_m), str(e["name"])))
    if not fits:
        offers = "; ".join(offer(e) for e in entries.values() if e.get("kind") in kinds) or "no model of that kind"
        raise DataError(f"{folder / MANIFEST_NAME}: no model fits{' ' + wanted_for if wanted_for else ''}: wanted a "
                        f"{variant} model for cell {cell}, fiber length {length_m:.2f} m (±{LENGTH_REL_TOL:.0%}); "
                        f"it offers: {offers}")
    return folder / min(fits)[1]


def verify(path: Path) -> None:
    """If ``path``'s folder has a manifest, the file must be listed in it with the same sha256 (one-line `DataError`)."""
    path = Path(path)
    entries = read_manifest(path.parent)
    if entries is None:
        return
    fix = "restore the file, or if you changed it on purpose rewrite the manifest with `python -m coiler.predictor.manifest`"
    entry = entries.get(path.name)
    if entry is None:
        raise DataError(f"{path}: not listed in {path.parent / MANIFEST_NAME}; {fix}")
    got = file_sha256(path)
    if got != entry.get("sha256"):
        raise DataError(f"{path}: sha256 {got[:12]}… does not match {path.parent / MANIFEST_NAME} "
                        f"({str(entry.get('sha256'))[:12]}…): the shipped model was altered or corrupted; {fix}")


def write_manifest_entry(path: Path) -> dict:
    """Add (or replace) ``path``'s entry in its folder's manifest.json (created if absent); other entries are kept as
    they are (not re-hashed), so `--models DIR` offers a new model (adapted, exported) next to the ones already there."""
    path = Path(path)
    entries = read_manifest(path.parent) or {}
    entry = describe(path)
    entries[entry["name"]] = entry
    doc = {"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "models": [entries[k] for k in sorted(entries)]}
    (path.parent / MANIFEST_NAME).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return entry


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m coiler.predictor.manifest", description="(re)write or check models/manifest.json")
    parser.add_argument("--folder", type=Path, default=MODELS_DIR, help="models folder (default: the shipped coiler/models)")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if the manifest is out of date")
    args = parser.parse_args(argv)
    fresh = build_manifest(args.folder)
    if args.check:
        try:
            current = json.loads((args.folder / MANIFEST_NAME).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            current = None
        ok = current == fresh
        print(f"{args.folder / MANIFEST_NAME}: {'up to date' if ok else 'out of date'}", file=sys.stderr)
        return 0 if ok else 1
    print(f"wrote {write_manifest(args.folder)} ({len(fresh['models'])} files)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

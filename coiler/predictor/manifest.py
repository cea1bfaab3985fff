"""The models manifest: what each shipped model file is, and its sha256, in ``coiler/models/manifest.json``.

A TorchScript file is code (loading it runs its graph), an .npz is data; either way coiler only loads a file of a
folder that holds a ``manifest.json`` if its sha256 matches the manifest's entry (`verify`), so a shipped model that
was altered or corrupted is refused with one line instead of being run. A file given by the user from elsewhere
(``--model PATH``) has no manifest next to it and is trusted by the user.

Format (JSON, ``format`` = "coiler-model-manifest", ``format_version`` = 1)::

    {"format": ..., "format_version": 1, "models": [
        {"name": "pignn_fiber_0p6.pt", "kind": "torchscript" | "pt2" | "fkm", "variant": "pignn" | "no_physics" | "fkm",
         "fiber": "fiber_0p6", "length_m": 0.6, "N": 13, "d": 2, "n_u": 3, "dt_s": 0.1, "m": 2 (history; null for fkm),
         "sha256": "...", "bytes": 181234},
        ...]}

Readers ignore fields they do not know (new ones may be added without a version bump); ``name`` and ``sha256`` are
what `verify` needs. (Re)write it after changing a shipped model with ``python -m coiler.predictor.manifest``
(``--check`` only compares).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import zipfile
from pathlib import Path

from coiler.core.errors import DataError

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "coiler-model-manifest"
MANIFEST_VERSION = 1
KINDS = {".pt": "torchscript", ".pt2": "pt2", ".npz": "fkm"}
VARIANTS = ("no_physics", "pignn", "fkm")  # file names are <variant>_<fiber>.<ext>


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
    import numpy as np

    with np.load(path, allow_pickle=False) as z:
        return json.loads(str(z["metadata"]))


def describe(path: Path) -> dict:
    """The manifest entry of one model file."""
    path = Path(path)
    kind = KINDS[path.suffix]
    try:
        meta = _metadata(path, kind)
    except Exception:  # noqa: BLE001 — an unreadable archive still gets its sha256 entry, with unknown fields
        meta = {}
    variant = next((v for v in VARIANTS if path.stem.startswith(v + "_")), "")
    fiber = meta.get("fiber") or {}
    return {"name": path.name, "kind": kind, "variant": variant, "fiber": fiber.get("name", path.stem[len(variant) + 1:]),
            "length_m": fiber.get("length_m"), "N": meta.get("N"), "d": meta.get("d"), "n_u": meta.get("n_u"),
            "dt_s": meta.get("dt_s"), "m": meta.get("m"), "sha256": file_sha256(path), "bytes": path.stat().st_size}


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
        return {str(e["name"]): e for e in doc["models"]}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise DataError(f"{path}: not a readable {MANIFEST_FORMAT} ({type(err).__name__})") from None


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


def main(argv: list[str] | None = None) -> int:
    from coiler.predictor.export import MODELS_DIR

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

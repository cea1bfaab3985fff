"""The user-level cache folder and atomic file writes.

Things worth keeping across batches and projects (today: camera calibrations, keyed by the camera configuration) live in
``$COILER_CACHE`` if set, else the platform's cache folder (``$XDG_CACHE_HOME/coiler`` or ``~/.cache/coiler`` on Linux,
``~/Library/Caches/coiler`` on macOS, ``%LOCALAPPDATA%\\coiler\\Cache`` on Windows). Files are written atomically (a temp
file in the same folder, then ``os.replace``), so parallel workers never read a half-written file and a killed writer leaves
at most a stray ``.tmp`` file behind.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

TMP_SUFFIX = ".tmp"


def cache_dir() -> Path:
    """The cache root (not created here)."""
    env = os.environ.get("COILER_CACHE")
    if env:
        return Path(env).expanduser()
    home = Path.home()
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "coiler"
    if sys.platform.startswith("win"):
        base = os.environ.get("LOCALAPPDATA")
        return (Path(base) if base else home / "AppData" / "Local") / "coiler" / "Cache"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else home / ".cache") / "coiler"


def atomic_write_bytes(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_write_text(path: Path | str, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))

"""Checks of user-given numbers and output paths, done before any long work starts.

Two kinds of helpers:

- ``check_writable_dir`` / ``check_writable_file``: an output folder or file the command will write, checked up
  front (a file where a folder is expected, a folder where a file is expected, a parent that is a file or not
  writable), so a long drive or collection never ends in a traceback at its last line. Permission bits are not the
  whole story (root may "write" /proc or a read-only mount by them), so each check then creates what is missing — the
  folders, the file, or a probe file in an existing folder — and removes it again: they leave nothing behind.
- argparse ``type=`` factories (``int_range``, ``float_range``, ``seed``, ``names``, ``out_dir``, ``out_file``):
  argparse calls them while parsing, so a bad value stops the command before anything is built; their message
  names what was expected (argparse prefixes it with the option, e.g. ``argument --seed: expected an integer
  >= 0, got '-1'``).

Every failure is a one-line `UsageError` (exit code 2 in the CLI).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from coiler.core.errors import UsageError

SEED_MAX = 2**32 - 1  # numpy's SeedSequence and the rig take seeds in [0, 2^32)


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_parent(path: Path, what: str) -> None:
    anchor = _nearest_existing(path.parent if path.parent != path else path)
    if not anchor.is_dir():
        raise UsageError(f"{what} {path}: cannot be created, {anchor} is a file, not a folder")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {path}: folder {anchor} is not writable")


def _try_writing(path: Path, what: str, shown: Path, file: bool) -> None:
    """Create ``path``'s missing folders and (``file``) the file itself, or a probe file in the existing folder ``path``,
    then remove what was created; a failure is the `UsageError` naming what could not be created and why."""
    target = path.absolute()
    missing = []
    p = target.parent if file else target
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    created: list[Path] = []
    try:
        for folder in reversed(missing):
            os.mkdir(folder)
            created.append(folder)
        if file and not target.exists():
            os.close(os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
            created.append(target)
        elif file:
            with open(target, "ab"):  # opened for appending, nothing written: the file stays as it is
                pass
        else:
            fd, probe = tempfile.mkstemp(prefix=".coiler-probe-", dir=target)
            os.close(fd)
            os.unlink(probe)
    except OSError as err:
        failed = err.filename if err.filename is not None else target
        raise UsageError(f"{what} {shown}: cannot create {failed} ({err.strerror or type(err).__name__})") from None
    finally:
        for made in reversed(created):
            try:
                if made.is_dir():
                    os.rmdir(made)
                else:
                    os.unlink(made)
            except OSError:
                pass


def check_writable_dir(path: Path | str, what: str = "output folder") -> Path:
    """``path`` is an existing writable folder or can be created; raises `UsageError` otherwise. Leaves nothing behind."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise UsageError(f"{what} {path}: is a file, expected a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{what} {path}: folder is not writable")
    else:
        _check_parent(path / "x", what)
    _try_writing(path, what, path, file=False)
    return path


def check_writable_file(path: Path | str, what: str = "output file", suffixes: tuple[str, ...] = ()) -> Path:
    """``path`` can be written as a file (overwriting a file is fine; a folder is not); optional required suffixes."""
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise UsageError(f"{what} {path}: expected a file name ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise UsageError(f"{what} {path}: is a folder, expected a file")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{what} {path}: file is not writable")
    _check_parent(path, what)
    _try_writing(path, what, path, file=True)
    return path


def check_readable_file(path: Path | str, what: str = "input file") -> Path:
    """``path`` is an existing regular file."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{what} {path}: is a folder, expected a file")
    if not path.is_file():
        raise UsageError(f"{what} {path}: file not found")
    return path


def check_readable_dir(path: Path | str, what: str = "input folder") -> Path:
    """``path`` is an existing folder."""
    path = Path(path)
    if path.is_file():
        raise UsageError(f"{what} {path}: is a file, expected a folder")
    if not path.is_dir():
        raise UsageError(f"{what} {path}: folder not found")
    return path


# ------------------------------------------------------------------------------------ argparse types
def _typed(fn: Callable, name: str) -> Callable:
    fn.__name__ = name  # argparse names the type in some of its messages
    return fn


def int_range(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi] (either bound optional)."""
    rule = " and ".join(r for r in ((f">= {lo}" if lo is not None else ""), (f"<= {hi}" if hi is not None else "")) if r)
    expected = f"an integer {rule}".strip()

    def parse(text: str) -> int:
        try:
            value = int(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return _typed(parse, "int")


def float_range(lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
                unit: str = "") -> Callable[[str], float]:
    """argparse type: a finite number in [lo, hi] (``lo_open``/``hi_open`` exclude the bound); NaN/inf refused."""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    expected = "a finite number" + (" " + " and ".join(parts) if parts else "") + (f" ({unit})" if unit else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        bad = not math.isfinite(value)
        bad = bad or (lo is not None and (value <= lo if lo_open else value < lo))
        bad = bad or (hi is not None and (value >= hi if hi_open else value > hi))
        if bad:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return _typed(parse, "float")


def seed(text: str) -> int:
    """argparse type: a trial/data seed, an integer in [0, 2^32 − 1]."""
    return int_range(0, SEED_MAX)(text)


def names(text: str) -> list[str]:
    """argparse type: a non-empty comma-separated list of names ('a,b,c'); blanks between commas are dropped."""
    out = [t.strip() for t in str(text).split(",") if t.strip()]
    if not out:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of at least one name, got {text!r}")
    return out


def _argparse_check(check: Callable, *extra) -> Callable[[str], Path]:
    def parse(text: str) -> Path:
        try:
            return check(Path(text), "path", *extra)
        except UsageError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return _typed(parse, "path")


def out_dir(text: str) -> Path:
    """argparse type: an output folder (`check_writable_dir`)."""
    return _argparse_check(check_writable_dir)(text)


out_dir.writes = "folder"  # marks an output option (tests sweep every option so marked with unwritable paths)


def out_file(*suffixes: str) -> Callable[[str], Path]:
    """argparse type factory: an output file (`check_writable_file`), optionally with one of ``suffixes``."""
    parse = _argparse_check(check_writable_file, tuple(suffixes))
    parse.writes, parse.suffixes = "file", tuple(suffixes)
    return parse


def in_file(text: str) -> Path:
    """argparse type: an existing input file (`check_readable_file`)."""
    return _argparse_check(check_readable_file)(text)


def in_dir(text: str) -> Path:
    """argparse type: an existing input folder (`check_readable_dir`)."""
    return _argparse_check(check_readable_dir)(text)

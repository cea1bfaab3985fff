"""Every output path of every command is checked before any work: an unwritable one is one line on stderr, exit 2.

The sweep walks the real parser (`coiler.cli.build_parser`): every option whose type is an output check
(`coiler.core.checks.out_dir` / `out_file`, marked ``writes``) gets paths that cannot be written — under /proc (where
permission bits say "writable" to root, but nothing can be created), under a regular file, a folder where a file is
expected — and must be refused while parsing. A second test keeps the sweep honest: options that name an output
(``--out``, ``--runs``, ...) must carry the mark, so a new one typed as a bare ``Path`` fails here.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from coiler.cli import build_parser, main
from coiler.core.checks import check_writable_dir, check_writable_file

OUTPUT_NAMES = {"--out", "--runs", "--save-images", "--out-dir", "--output"}
# What the sweep must find (a floor: more is fine): (command words, option or positional dest)
EXPECTED = {
    ("run", "--runs"), ("trials", "--out"), ("trials", "--runs"), ("report", "dir"), ("demo", "--out"),
    ("calibrate", "--out"), ("calibrate", "--save-images"), ("make-task", "--out"), ("collect", "--out"),
    ("import", "--out"), ("train", "--out"), ("fit-fkm", "--out"), ("adapt", "--out"), ("export", "--out"),
    ("bench variants", "--out"), ("bench loop", "--runs"), ("bench trials", "--runs"), ("bench adapt", "--out"),
    ("bench faults", "--runs"), ("bench adapt-online", "--runs"), ("bench soak", "--runs"), ("bench deform", "--out"),
}


def _actions(parser: argparse.ArgumentParser, words: tuple[str, ...] = ()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _actions(sub, (*words, name))
        else:
            yield words, action


def _name(action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest


def output_options() -> list[tuple[tuple[str, ...], argparse.Action]]:
    return [(w, a) for w, a in _actions(build_parser()) if getattr(a.type, "writes", None)]


def _bad_paths(tmp: Path, action) -> list[str]:
    afile = tmp / "afile"
    afile.write_text("x")
    if action.type.writes == "file":
        name = "out" + (action.type.suffixes[0] if action.type.suffixes else ".txt")
        return [f"/proc/{name}", f"/proc/x/{name}", str(afile / name), str(tmp)]
    return ["/proc/x", "/proc/x/y", str(afile), str(afile / "sub")]


def test_every_output_option_is_marked_and_found():
    found = {(" ".join(w), _name(a)) for w, a in output_options()}
    assert EXPECTED <= found, EXPECTED - found
    unmarked = [(" ".join(w), _name(a)) for w, a in _actions(build_parser())
                if set(a.option_strings) & OUTPUT_NAMES and not getattr(a.type, "writes", None)]
    assert not unmarked, f"output options typed without an output check: {unmarked}"


@pytest.mark.parametrize("words, action", output_options(), ids=lambda v: " ".join(v) if isinstance(v, tuple) else _name(v))
def test_an_unwritable_output_path_is_one_line_and_exit_2(words, action, tmp_path, capsys):
    for bad in _bad_paths(tmp_path, action):
        argv = [*words, *([action.option_strings[0], bad] if action.option_strings else [bad])]
        rc = main(argv)
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.strip()]
        assert rc == 2, (argv, err)
        assert len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert lines[0].startswith("coiler: error: ") and bad in lines[0], (argv, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing was created on the way


def test_the_issue_example_refuses_before_any_work(tmp_path):
    """`coiler run --task case1 --runs /proc/x` as a user runs it: the whole stderr is the one line, exit 2 (no
    simulation, no pybullet banner, no traceback)."""
    proc = subprocess.run([sys.executable, "-m", "coiler.cli", "run", "--task", "case1", "--runs", "/proc/x"],
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("coiler: error: run: argument --runs: path /proc/x: cannot create /proc/x"), lines[0]


def test_an_unwritable_calibration_cache_is_refused_before_calibrating(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COILER_CACHE", "/proc/x/coiler")
    assert main(["calibrate", "--cell", "dual"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "calibration cache folder ($COILER_CACHE)" in err[0] and "/proc/x" in err[0], err


def test_the_checks_probe_for_real_and_leave_nothing_behind(tmp_path):
    """The checks create what is missing and remove it: nothing is left, an existing file keeps its bytes and time."""
    assert check_writable_dir(tmp_path / "a/b") == tmp_path / "a/b"
    assert check_writable_file(tmp_path / "c/d/e.h5", suffixes=(".h5",)) == tmp_path / "c/d/e.h5"
    kept = tmp_path / "kept.json"
    kept.write_text("{}")
    os.utime(kept, (1_000_000_000, 1_000_000_000))
    assert check_writable_file(kept) == kept and check_writable_dir(tmp_path) == tmp_path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.json"]
    assert kept.read_text() == "{}" and kept.stat().st_mtime == 1_000_000_000

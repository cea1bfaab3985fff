"""Seeded input fuzzing for `tests/test_fuzz_inputs.py`: mutations of YAML files, CLI numbers and file bytes.

Each case is a `coiler` command line (plus the files it reads, already written). `run_case` runs it in-process with a
wall-time limit and classifies the outcome: ``ok-error`` (exit 2 with exactly one ``coiler: error:`` line on stderr),
``ok-run`` (exit 0/1: a valid run), or a failure (``traceback``, ``hang``, ``bad-error`` — more than one line, ...).
Run as a script (``python tests/fuzz_inputs.py CASES.json``) it runs a list of cases in a fresh process and prints
one JSON result per line, "start" lines first, so a hard crash (a native library aborting) names its case.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import random
import signal
import sys
import traceback

EVIL_VALUES = [float("nan"), float("inf"), float("-inf"), -1, 0, -0.0, 1e20, -1e20, 1e-300, 2**64, "text", "", None, [], {},
               True, [1, 2, 3], "1e3", [[0.0]], {"x": 1}]
EVIL_NUMBERS = ["nan", "inf", "-inf", "-1", "0", "-0", "1e308", "1e-320", "abc", "", "0x10", "1_0", " 2 ", "9" * 30, "-1e3",
                "3.5", "1e3", "+", "--", "1,2"]


class FuzzTimeout(BaseException):
    """Raised by the alarm inside a case that runs too long (a BaseException so no `except Exception` swallows it)."""


def _on_alarm(signum, frame):
    raise FuzzTimeout()


def run_case(argv: list[str], timeout_s: int = 30) -> dict:
    """Run ``coiler <argv>`` in-process; returns {"kind", "rc", "stderr"} (kind: ok-error, ok-run or a failure)."""
    from coiler.cli import main

    err, out = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(timeout_s)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            rc = main(list(argv))
    except FuzzTimeout:
        return {"kind": "hang", "rc": None, "stderr": err.getvalue()[-800:]}
    except BaseException:  # noqa: BLE001 — anything escaping main is the failure we are looking for
        return {"kind": "traceback", "rc": None, "stderr": (err.getvalue()[-400:] + traceback.format_exc())[-2500:]}
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    text = err.getvalue()
    lines = [line for line in text.splitlines() if line.strip()]
    if rc == 2:
        good = len(lines) == 1 and lines[0].startswith("coiler: error: ") and "Traceback" not in text
        return {"kind": "ok-error" if good else "bad-error", "rc": rc, "stderr": text[-800:]}
    if rc in (0, 1):
        return {"kind": "ok-run", "rc": rc, "stderr": text[-300:]}
    return {"kind": "bad-exit", "rc": rc, "stderr": text[-800:]}


# --------------------------------------------------------------------------------------------- YAML mutations
def _leaves(doc, path=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(doc, list) and doc:
        for i, v in enumerate(doc):
            yield from _leaves(v, path + (i,))
    yield path


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def mutate_doc(doc, rng: random.Random) -> tuple[object, str]:
    """One structural mutation of a parsed YAML document; returns (new doc, description)."""
    doc = copy.deepcopy(doc)
    paths = [p for p in _leaves(doc) if p]
    path = rng.choice(paths)
    parent, key = _get(doc, path[:-1]), path[-1]
    op = rng.choice(["value", "value", "value", "scale", "delete", "unknown", "resize"])
    where = ".".join(str(p) for p in path)
    if op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
        factor = rng.choice([-1.0, 0.0, 1e-6, 1e-3, 10.0, 1e3, 1e6, 1e12])
        parent[key] = parent[key] * factor
        return doc, f"{where} *= {factor}"
    if op == "delete" and isinstance(parent, dict):
        del parent[key]
        return doc, f"del {where}"
    if op == "unknown" and isinstance(parent, dict):
        parent["fuzz_unknown_key"] = 1
        return doc, f"unknown key beside {where}"
    if op == "resize" and isinstance(parent, list):
        if rng.random() < 0.5:
            del parent[key]
            return doc, f"drop element {where}"
        parent.append(copy.deepcopy(parent[key]))
        return doc, f"duplicate element {where}"
    value = rng.choice(EVIL_VALUES)
    parent[key] = copy.deepcopy(value)
    return doc, f"{where} = {value!r}"


def mutate_text(text: str, rng: random.Random) -> tuple[bytes, str]:
    """One byte-level mutation of a YAML file's text."""
    data = bytearray(text.encode("utf-8"))
    op = rng.choice(["truncate", "latin1", "flip", "garbage", "empty"])
    if op == "truncate":
        n = rng.randrange(len(data))
        return bytes(data[:n]), f"truncated to {n} bytes"
    if op == "latin1":
        i = rng.randrange(len(data))
        return bytes(data[:i] + b"\xe9\xff" + data[i:]), f"non-UTF-8 bytes at {i}"
    if op == "flip":
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        return bytes(data), f"bit flip at byte {i}"
    if op == "garbage":
        junk = rng.choice([b"{[", b"key: : :\n", b"- - -\n\t- x", b"&a [*a, *a]", b"!!python/object:os.system {}", b"\x00\x01"])
        i = rng.randrange(len(data))
        return bytes(data[:i] + junk + data[i:]), f"inserted {junk!r} at {i}"
    return b"", "empty file"


# --------------------------------------------------------------------------------------------- byte mutations
def mutate_bytes(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """One mutation of a binary file (model, checkpoint, dataset)."""
    data = bytearray(data)
    op = rng.choice(["flip", "flip", "flips", "truncate", "zero", "random", "append"])
    if op == "flip":
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        return bytes(data), f"bit flip at byte {i}"
    if op == "flips":
        idx = sorted(rng.randrange(len(data)) for _ in range(16))
        for i in idx:
            data[i] = rng.randrange(256)
        return bytes(data), f"16 random bytes at {idx[:4]}..."
    if op == "truncate":
        n = rng.randrange(len(data))
        return bytes(data[:n]), f"truncated to {n} of {len(data)} bytes"
    if op == "zero":
        i = rng.randrange(len(data))
        n = rng.randrange(1, 4096)
        data[i:i + n] = bytes(len(data[i:i + n]))
        return bytes(data), f"zeroed {n} bytes at {i}"
    if op == "random":
        return rng.randbytes(rng.randrange(1, 4096)), "random bytes"
    return bytes(data) + rng.randbytes(100), "100 junk bytes appended"


if __name__ == "__main__":
    cases = json.loads(open(sys.argv[1]).read())
    for i, case in enumerate(cases):
        print(json.dumps({"start": i}), flush=True)
        res = run_case(case["argv"], timeout_s=case.get("timeout_s", 30))
        print(json.dumps({"i": i, **res}), flush=True)

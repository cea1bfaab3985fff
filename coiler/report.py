"""Printing a command's figures: human-readable lines, and with --json one JSON object last on stdout."""

from __future__ import annotations

import json
import math
from typing import Any


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(result: dict) -> str:
    """One-line JSON of ``result``; numpy scalars/arrays converted, non-finite floats become null."""
    return json.dumps(_jsonable(result), sort_keys=False)


def emit(result: dict, as_json: bool) -> None:
    """Print ``result``: as ``key: value`` lines, or (``as_json``) as exactly one JSON line."""
    if as_json:
        print(to_json(result), flush=True)
        return
    for key, value in _jsonable(result).items():
        print(f"{key}: {json.dumps(value) if isinstance(value, (dict, list)) else value}")

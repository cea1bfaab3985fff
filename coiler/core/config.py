"""Validated configuration: strict pydantic models loaded from YAML under ``configs/``.

Unknown keys are rejected (``extra='forbid'``) and every validation failure becomes a one-line
`ConfigError` naming the file, the field and what was expected. Models are frozen: a config is
read once at start-up and never mutated.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from coiler.core.errors import ConfigError, UnknownNameError

M = TypeVar("M", bound=BaseModel)
UnitFloat = Annotated[float, Field(ge=0.0, le=1.0)]  # a number in [0, 1] (colour channels, fractions)


class StrictModel(BaseModel):
    """Base for every config model: frozen, unknown keys forbidden, no NaN/inf in any float field."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, validate_default=True, allow_inf_nan=False)


#: The package the repository's top-level ``configs/`` folder is installed as (pyproject.toml: package-dir).
CONFIG_PACKAGE = "coiler._configs"


def config_root() -> Path:
    """Folder holding the shipped configs: ``$COILER_CONFIGS`` if set, else the installed `CONFIG_PACKAGE`.

    The package is the repository's ``configs/`` itself in an editable install and a copy of it inside the wheel, so
    the same lookup works for both (importlib.resources; neither the working directory nor the checkout matters).
    """
    env = os.environ.get("COILER_CONFIGS")
    if env:
        root = Path(env)
    else:
        try:
            root = Path(str(importlib.resources.files(CONFIG_PACKAGE)))
        except ModuleNotFoundError:
            raise ConfigError(f"shipped configs not found: package {CONFIG_PACKAGE} is not installed "
                              "(install coiler with pip, or set COILER_CONFIGS to the project's configs/ folder)") from None
    if not root.is_dir():
        raise ConfigError(f"{root}: config folder not found (set COILER_CONFIGS to the project's configs/ folder)")
    return root


def _format_validation_error(path: Path | str, err: ValidationError) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "<root>"
    kind = first["type"]
    if kind == "value_error":  # our own validators: drop pydantic's "Value error, " prefix
        first = {**first, "msg": str(first["msg"]).removeprefix("Value error, ")}
    if kind == "extra_forbidden":
        return f"{path}: unknown key '{loc}'"
    if kind == "missing":
        return f"{path}: field '{loc}': missing (required)"
    if loc == "<root>":
        return f"{path}: {first['msg']}"
    value = first.get("input")
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return f"{path}: field '{loc}': {first['msg']}, got {shown}"


def validate(model: type[M], data: Any, source: Path | str) -> M:
    """Validate ``data`` against ``model``; raise a one-line `ConfigError` naming ``source`` on failure."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of fields, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_validation_error(source, err)) from None


def read_yaml(path: Path | str) -> Any:
    """Read a YAML file; a missing, unreadable, non-UTF-8 or malformed file raises a one-line `ConfigError`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}); expected a YAML file") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror or type(err).__name__})") from None
    try:
        return yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None


def load(model: type[M], path: Path | str) -> M:
    """Load and validate a YAML config file into ``model``."""
    return validate(model, read_yaml(path), path)


def resolve_named(kind: str, name_or_path: str) -> Path:
    """Resolve a config by short name (``configs/<kind>/<name>.yaml``) or by an explicit YAML path.

    ``kind`` is a folder of ``configs/`` such as ``fibers`` or ``tasks``. An unknown name raises
    `UnknownNameError` listing the known ones.
    """
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise ConfigError(f"{candidate}: file not found")
        return candidate
    folder = config_root() / kind
    path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.yaml"))
        singular = kind[:-1] if kind.endswith("s") else kind
        raise UnknownNameError(f"unknown {singular} '{name_or_path}': expected one of {', '.join(known) or '(none)'} or a path to a .yaml file")
    return path


def load_named(model: type[M], kind: str, name_or_path: str) -> M:
    """`load` a config given by short name or path (see `resolve_named`)."""
    return load(model, resolve_named(kind, name_or_path))

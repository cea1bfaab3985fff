"""The import floors of the layout table (docs/layout.md): the core imports nothing of the project, the parts (sim_rig,
perception, controllers) import only the core and never each other, and only the CLI imports command modules."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("sim_rig", "perception", "controllers")


def _imports(path: Path) -> set[str]:
    """Every module a file imports (top level and inside functions); relative imports resolved to absolute names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                found.add(f"{base}.{node.module}" if node.module else base)
            elif node.module:
                found.add(node.module)
    return found


def _project(name: str) -> str | None:
    top = name.split(".")[0]
    if top == "coiler":
        return "coiler.core" if name == "coiler.core" or name.startswith("coiler.core.") else name
    return top if top in PARTS else None


def _files(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("folder", ["coiler/core", *PARTS])
def test_lower_floors_import_only_the_core(folder):
    own = folder.replace("/", ".")
    bad = []
    for path in _files(folder):
        for name in _imports(path):
            target = _project(name)
            if target is None or target == "coiler.core" or target.startswith(own):
                continue
            bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, bad


def test_only_the_cli_imports_command_modules():
    bad = []
    for path in _files("coiler") + [p for part in PARTS for p in _files(part)]:
        if path.parent.name == "commands" or path.name == "cli.py":
            continue
        bad += [f"{path.relative_to(ROOT)} imports {n}" for n in _imports(path) if n.startswith("coiler.commands")]
    assert not bad, bad


def test_the_check_sees_a_violation(tmp_path):
    probe = ROOT / "controllers" / "_floor_probe_tmp.py"
    probe.write_text("from sim_rig.rig import SimRig\nfrom coiler.trial import run_trial\n")
    try:
        names = _imports(probe)
        assert {_project(n) for n in names} == {"sim_rig", "coiler.trial"}
    finally:
        probe.unlink()

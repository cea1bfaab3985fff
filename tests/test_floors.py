"""The import floors of the layout table (docs/layout.md): the core imports nothing of the project, the parts (sim_rig,
perception, controllers) import only the core and never each other, only the CLI imports command modules, and no
module imports itself through others (no import circle; imports inside functions count as much as top-level ones)."""

from pathlib import Path

import pytest
from import_graph import ROOT, circles, import_statements, module_graph, write_package

PARTS = ("sim_rig", "perception", "controllers")


def _imports(path: Path) -> set[str]:
    """Every module a file imports (top level and inside functions); relative imports resolved to absolute names."""
    return {stmt.module for stmt in import_statements(path)}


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


def test_no_import_circle():
    graph = module_graph()
    assert len(graph) > 100 and {"coiler.loop", "coiler.dual_trial"} <= graph["coiler.trial"]  # the graph is seen
    found = circles(graph)
    assert not found, found


def test_the_circle_check_sees_a_circle(tmp_path):
    """A probe package whose modules import each other, one of them inside a function, is reported; an edge less is not."""
    pkg = write_package(tmp_path, "probe", {
        "a": "from probe import b\n",
        "b": "import probe.c\n",
        "c": "def f():\n    from .a import thing\n    return thing\n",
        "d": "from probe import a, c\n",
    })
    graph = module_graph(tmp_path, ("probe",))
    assert graph["probe.c"] == {"probe.a"} and graph["probe.d"] == {"probe.a", "probe.c"}
    assert circles(graph) == [["probe.a", "probe.b", "probe.c"]]
    (pkg / "c.py").write_text("def f():\n    return 1\n")
    assert circles(module_graph(tmp_path, ("probe",))) == []

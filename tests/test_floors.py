"""The import floors of the layout table (docs/layout.md): the core imports nothing of the project, the parts (sim_rig,
perception, controllers) import only the core and never each other, only the CLI imports command modules, and no
module imports itself through others (no import circle; imports inside functions count as much as top-level ones)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("sim_rig", "perception", "controllers")


def _import_nodes(path: Path, root: Path = ROOT):
    """(absolute module name, imported names) of every import statement of a file, top level and inside functions."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = ".".join(path.relative_to(root).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                yield (f"{base}.{node.module}" if node.module else base), tuple(a.name for a in node.names)
            elif node.module:
                yield node.module, tuple(a.name for a in node.names)


def _imports(path: Path) -> set[str]:
    """Every module a file imports (top level and inside functions); relative imports resolved to absolute names."""
    return {name for name, _ in _import_nodes(path)}


def _module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_graph(root: Path, folders: tuple[str, ...]) -> dict[str, set[str]]:
    """module -> the project modules it imports. ``from a import b`` names the module a.b when there is one, else a;
    ``import a.b.c`` names the longest project module it starts with."""
    files = {_module_name(p, root): p for folder in folders for p in sorted((root / folder).rglob("*.py"))}

    def resolve(name: str) -> str | None:
        while name not in files:
            if "." not in name:
                return None
            name = name.rsplit(".", 1)[0]
        return name

    graph = {}
    for module, path in files.items():
        targets = set()
        for name, names in _import_nodes(path, root):
            subs = [f"{name}.{n}" for n in names if f"{name}.{n}" in files]
            targets |= set(subs) if subs and len(subs) == len(names) else {*subs, resolve(name)}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: strongly connected groups of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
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


def test_no_import_circle():
    graph = _module_graph(ROOT, ("coiler", *PARTS))
    assert len(graph) > 100 and {"coiler.loop", "coiler.dual_trial"} <= graph["coiler.trial"]  # the graph is seen
    circles = _circles(graph)
    assert not circles, circles


def test_the_circle_check_sees_a_circle(tmp_path):
    """A probe package whose modules import each other, one of them inside a function, is reported; an edge less is not."""
    pkg = tmp_path / "probe"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from probe import b\n")
    (pkg / "b.py").write_text("import probe.c\n")
    (pkg / "c.py").write_text("def f():\n    from .a import thing\n    return thing\n")
    (pkg / "d.py").write_text("from probe import a, c\n")
    graph = _module_graph(tmp_path, ("probe",))
    assert graph["probe.c"] == {"probe.a"} and graph["probe.d"] == {"probe.a", "probe.c"}
    assert _circles(graph) == [["probe.a", "probe.b", "probe.c"]]
    (pkg / "c.py").write_text("def f():\n    return 1\n")
    assert _circles(_module_graph(tmp_path, ("probe",))) == []

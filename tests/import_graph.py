"""The project's import statements read from the source (ast), for the layering and lazy-import checks: which module
imports which, at module level or inside a function, and the import circles of the resulting graph."""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("coiler", "sim_rig", "perception", "controllers")


@dataclass(frozen=True)
class ImportStmt:
    """One import statement: the absolute module it names, the names it takes from it (``from m import a, b``), its line,
    and the function it sits in (None at module level)."""

    module: str
    names: tuple[str, ...]
    line: int
    function: str | None


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_statements(path: Path, root: Path = ROOT) -> list[ImportStmt]:
    """Every import statement of a file, top level and inside functions; relative imports resolved to absolute names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module_name(path, root) if path.name == "__init__.py" else module_name(path, root).rpartition(".")[0]
    found: list[ImportStmt] = []

    def visit(node: ast.AST, function: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend(ImportStmt(a.name, (), child.lineno, function) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.rsplit(".", child.level - 1)[0] if child.level > 1 else package
                    name = f"{base}.{child.module}" if child.module else base
                else:
                    name = child.module or ""
                found.append(ImportStmt(name, tuple(a.name for a in child.names), child.lineno, function))
            else:  # a class body at module level runs at import, as the module's own statements do
                visit(child, child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else function)

    visit(tree, None)
    return found


def project_files(root: Path = ROOT, folders: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    return {module_name(p, root): p for folder in folders for p in sorted((root / folder).rglob("*.py"))}


def targets(stmt: ImportStmt, files: dict[str, Path]) -> set[str]:
    """The project modules an import statement runs: ``from a import b`` names the module a.b when there is one, else a;
    ``import a.b.c`` names the longest project module it starts with. Empty for a module outside the project."""

    def resolve(name: str) -> str | None:
        while name not in files:
            if "." not in name:
                return None
            name = name.rsplit(".", 1)[0]
        return name

    subs = {f"{stmt.module}.{n}" for n in stmt.names if f"{stmt.module}.{n}" in files}
    if subs and len(subs) == len(stmt.names):
        return subs
    base = resolve(stmt.module)
    return subs | ({base} if base else set())


def module_graph(root: Path = ROOT, folders: tuple[str, ...] = PACKAGES, top_level_only: bool = False) -> dict[str, set[str]]:
    """module -> the project modules it imports (all imports, or only those run when the module is imported)."""
    files = project_files(root, folders)
    graph = {}
    for module, path in files.items():
        found: set[str] = set()
        for stmt in import_statements(path, root):
            if not (top_level_only and stmt.function is not None):
                found |= targets(stmt, files)
        graph[module] = {t for t in found if t != module}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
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


def write_package(root: Path, name: str, modules: dict[str, str]) -> Path:
    """A probe package ``root/name`` for the checks' own tests: an empty ``__init__.py`` and each module's source."""
    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for module, source in modules.items():
        (pkg / f"{module}.py").write_text(source)
    return pkg

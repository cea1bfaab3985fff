"""Cell branches stay in the cell configuration code: no comparison against a cell's name (``== "dual"``,
``cell == ...``, ``!= DUAL_CELL``) and no spatial-dimension branch (``d == 2``, ``dim == 3``, ``cfg.dimension == 3``)
anywhere else in the package code (read with ast). What the cells differ in belongs in their configuration.

Today's offenders are listed in `ALLOWED` by file and function: the list can only shrink (an entry whose function no
longer branches fails `test_every_allowed_offender_still_branches`, so it is deleted when fixed)."""

from __future__ import annotations

import ast
from pathlib import Path

from import_graph import PACKAGES, ROOT

CELL_NAMES = {"planar", "dual", "planar_one_arm", "dual_two_arm", "recorded_two_ends"}  # cells and model-manifest cells
DIMENSION_NAMES = {"d", "dim", "dims", "dimension"}  # a variable or attribute holding the spatial dimension (2 or 3)
CELL_CONFIGURATION = {"coiler/tasks.py"}  # where a task's cell and dimension are read from its file

#: file:function -> what it branches on; today's offenders (only ever delete entries)
ALLOWED = {
    "coiler/bench/adapt.py:_start_model": "manifest entry's cell == planar_one_arm",
    "coiler/bench/jacobian.py:run": "--cell picks the default tasks and the models offered; tasks must be on that cell",
    "coiler/bench/latency.py:run": "--cell picks the default task and the controllers offered",
    "coiler/bench/mpc.py:run": "--cell dual benches the two-arm MPC",
    "coiler/bench/perception.py:run": "--cell dual picks the multi-view bench",
    "coiler/bench/predictor.py:run": "--cell dual picks the 3D predictor, p.d == 3 its input",
    "coiler/commands/calibrate.py:run": "--cell dual calibrates every camera",
    "coiler/commands/collect.py:run": "--cell dual collects on the two-arm rig",
    "coiler/commands/make_task.py:run": "--cell dual drives both arms",
    "coiler/commands/trials.py:run": "dual tasks refused/handled apart",
    "coiler/controller_registry.py:check_cells": "dual tasks vs controllers offered on the cell",
    "coiler/core/types.py:twist_layout": "the twist layout of dimension 2 / 3",
    "coiler/qp_problems.py:record_problems": "recording is for two-arm tasks only",
    "coiler/predictor/adapt.py:check_fit": "the recording's cell must match the model's",
    "coiler/predictor/eval_study.py:default_model": "dataset's cell == dual_two_arm picks the dual models",
    "coiler/predictor/manifest.py:select": "an entry's cell == the wanted cell",
    "coiler/predictor/recordings.py:convert": "d == 3 recordings",
    "coiler/predictor/rod_step.py:__init__": "d == 2 rod step",
    "coiler/predictor/structured_fit.py:clamped_neighbours": "meta.d == 2",
    "coiler/predictor/structured_fit.py:has_surface": "meta.d == 2 (the table)",
    "coiler/run_folder.py:lift": "d == 3 keypoints",
    "perception/sensor.py:step": "dims 2 / 3",
    "perception/sensor.py:_points": "dims == 3",
    "perception/sensor.py:_emit": "dims == 2",
}


def _name(node: ast.AST) -> str | None:
    """The name a compared expression goes by: a variable, an attribute, a called function, a subscript's string key."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Call):
        return _name(node.func)
    if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, str):
        return node.slice.value
    return None


def _strings(node: ast.AST) -> set[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value}
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return {s for e in node.elts for s in _strings(e)}
    return set()


def branch_kind(node: ast.Compare) -> str | None:
    """'cell' for a comparison against a cell's name or of a cell, 'dimension' for a dimension against 2 or 3, else None.
    Identity tests (``cell is None``: was one given) are not branches; a called ``dim()`` is a tensor's rank."""
    if all(isinstance(op, ast.Is | ast.IsNot) for op in node.ops):
        return None
    sides = [node.left, *node.comparators]
    names = {n for n in map(_name, sides) if n is not None}
    variables = {n for n in map(_name, [s for s in sides if isinstance(s, ast.Name | ast.Attribute)]) if n is not None}
    if any(_strings(s) & CELL_NAMES for s in sides):
        return "cell"
    if any(n == "cell" or n.endswith(("_cell", "_CELL")) for n in names):
        return "cell"
    ints = {s.value for s in sides if isinstance(s, ast.Constant) and type(s.value) is int}
    if variables & DIMENSION_NAMES and ints & {2, 3}:
        return "dimension"
    return None


def cell_branches(path: Path, root: Path = ROOT) -> list[tuple[str, int, str]]:
    """(file:function, line, source) of every cell or dimension branch of a file (function '<module>' at top level)."""
    rel = path.relative_to(root).as_posix()
    found = []

    def visit(node: ast.AST, function: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Compare) and branch_kind(child):
                found.append((f"{rel}:{function}", child.lineno, ast.unparse(child)))
            visit(child, child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else function)

    visit(ast.parse(path.read_text(encoding="utf-8")), "<module>")
    return found


def offenders(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES, allowed: dict | None = None) -> list[str]:
    """Every cell or dimension branch outside the cell configuration code and not in ``allowed``."""
    allowed = ALLOWED if allowed is None else allowed
    bad = []
    for folder in packages:
        for path in sorted((root / folder).rglob("*.py")):
            if path.relative_to(root).as_posix() in CELL_CONFIGURATION:
                continue
            bad += [f"{where} line {line}: {text}" for where, line, text in cell_branches(path, root) if where not in allowed]
    return bad


def test_no_new_cell_branch_outside_the_cell_configuration():
    bad = offenders()
    assert not bad, "cell or dimension branches outside the cell configuration (put the difference in the cell's config):\n" + "\n".join(bad)


def test_every_allowed_offender_still_branches():
    present = {where for folder in PACKAGES for p in sorted((ROOT / folder).rglob("*.py")) for where, _, _ in cell_branches(p)}
    assert set(ALLOWED) <= present, sorted(set(ALLOWED) - present)


def test_the_check_fails_on_a_probe(tmp_path):
    """A probe package with each kind of branch is reported, line by line; the same code in the cell configuration file,
    or comparisons that are not cell branches (an array's ndim, a count of 2), are not."""
    pkg = tmp_path / "probe"
    pkg.mkdir()
    (pkg / "wiring.py").write_text(
        "def setup(task, meta, d, cfg, entry):\n"
        "    if task.cell == 'dual':\n"          # 2: a cell name
        "        pass\n"
        "    if d == 2:\n"                        # 4: a dimension
        "        pass\n"
        "    if cfg.dimension != 3:\n"            # 6: a dimension attribute
        "        pass\n"
        "    if entry['cell'] == meta.name:\n"    # 8: a cell, compared with anything
        "        pass\n"
        "    if task_cell(task) == DUAL_CELL:\n"  # 10: a cell constant
        "        pass\n"
        "    if meta.ndim == 3 or len(d) == 2 or x.dim() == 2 or task.cell is None or task.name == 'planar_demo':\n"  # 12: none
        "        pass\n"
        "    return 'planar' in (task.kind,)\n"   # 14: a cell name in a membership test
    )
    lines = [b.split(" line ")[1].split(":")[0] for b in offenders(tmp_path, ("probe",), allowed={})]
    assert lines == ["2", "4", "6", "8", "10", "14"], offenders(tmp_path, ("probe",), allowed={})
    assert offenders(tmp_path, ("probe",), allowed={"probe/wiring.py:setup": "probe"}) == []
    config = tmp_path / "coiler"
    config.mkdir()
    (config / "tasks.py").write_text((pkg / "wiring.py").read_text())
    assert offenders(tmp_path, ("coiler",), allowed={}) == []  # the cell configuration may branch


def test_offender_count():
    """The figure the layering work reports (a guard against the scanner silently finding nothing)."""
    found = [b for folder in PACKAGES for p in sorted((ROOT / folder).rglob("*.py")) for b in cell_branches(p)
             if not b[0].startswith(tuple(CELL_CONFIGURATION))]
    assert len({where for where, _, _ in found}) == len(ALLOWED) and len(found) >= len(ALLOWED)

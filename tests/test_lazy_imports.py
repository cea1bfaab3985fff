"""Imports sit at the top of a module. An import inside a function (a lazy import) needs a reason, and the reasons are
listed here: the import loads something heavy that the module itself does not load at import — torch (seconds of
start-up), pybullet (a banner on stdout), matplotlib, h5py, imageio or scipy's heavier subpackages (start-up time only
plots, datasets, videos or some algorithms need), an optional extra (rerun-sdk, ray) — or it is one of the `EXPLICIT`
exceptions, each with its own reason.

"Loads" is followed through the project: a lazy import of a project module is justified when that module, imported,
imports one of the heavy packages (at module level, through any chain of module-level imports). Every `coiler`
command module is imported when the CLI starts (to build its parser), so the start-up test below checks the result
the way a user meets it: ``coiler --help`` and a one-line bad-input error load none of the heavy packages."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from import_graph import ROOT, ImportStmt, import_statements, project_files, targets, write_package

#: heavy third-party packages (a package and its subpackages) and why an import of them (direct or through a project
#: module) may wait for its use. Start-up figures: on 2 cores shared with other jobs, so they vary several-fold.
SCIPY_PARTS = "start-up time: scipy.optimize, .spatial, .special and .interpolate add ~1.5 s to the CLI's start (measured 3.3-3.9 s vs 1.9-2.3 s)"
HEAVY = {
    "torch": "start-up time (22 s measured on the loaded machine, the heaviest by far): --help and one-line errors must not wait for it",
    "pybullet": "importing pybullet prints a banner on stdout: a one-line error must stay one line",
    "matplotlib": "start-up time (5.9 s measured): only the plots need it",
    "h5py": "start-up time (0.4 s measured): only dataset files need it",
    "imageio": "start-up time (0.1 s measured): only --video needs it",
    "rerun": "optional extra coiler[viz]: absent in a plain install",
    "ray": "optional extra coiler[ray]: absent in a plain install",
    "scipy.optimize": SCIPY_PARTS,
    "scipy.spatial": SCIPY_PARTS,
    "scipy.special": SCIPY_PARTS,
    "scipy.interpolate": SCIPY_PARTS,
}


def _heavy(module: str) -> set[str]:
    """The `HEAVY` entry a third-party module falls under (empty if none)."""
    return {h for h in HEAVY if module == h or module.startswith(h + ".")}

#: (module, function, imported module) -> reason, for lazy imports the heavy-package rule does not cover
EXPLICIT: dict[tuple[str, str, str], str] = {}


def _package_inits(module: str, files: dict[str, Path]) -> set[str]:
    parts = module.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts)) if ".".join(parts[:i]) in files}


def _heavy_loads(root: Path = ROOT, folders: tuple[str, ...] | None = None):
    """(module -> the heavy packages importing it loads, module -> its import statements, files)."""
    files = project_files(root) if folders is None else project_files(root, folders)
    statements = {m: import_statements(p, root) for m, p in files.items()}
    memo: dict[str, set[str]] = {}

    def loads(module: str, stack: frozenset = frozenset()) -> set[str]:
        if module in memo:
            return memo[module]
        if module in stack:  # an import circle (tests/test_floors.py fails on it): stop here
            return set()
        found = set()
        for stmt in statements[module]:
            if stmt.function is None:
                found |= _heavy(stmt.module)
                for t in targets(stmt, files):
                    for m in {t} | _package_inits(t, files):
                        if m != module:
                            found |= loads(m, stack | {module})
        memo[module] = found
        return found

    return loads, statements, files


def _needless_lazy_imports(root: Path = ROOT, folders: tuple[str, ...] | None = None,
                           explicit: dict | None = None) -> list[str]:
    """Every lazy import that loads no heavy package its module does not load already, and is not `EXPLICIT`."""
    explicit = EXPLICIT if explicit is None else explicit
    loads, statements, files = _heavy_loads(root, folders)
    bad = []
    for module, stmts in statements.items():
        own = loads(module)
        for stmt in stmts:
            if stmt.function is None or (module, stmt.function, stmt.module) in explicit:
                continue
            if _stmt_loads(stmt, files, loads) - own:
                continue
            bad.append(f"{files[module].relative_to(root)}:{stmt.line} ({stmt.function}) imports {stmt.module}")
    return bad


def _stmt_loads(stmt: ImportStmt, files: dict[str, Path], loads) -> set[str]:
    found = _heavy(stmt.module)
    for t in targets(stmt, files):
        for m in {t} | _package_inits(t, files):
            found |= loads(m)
    return found


def test_every_lazy_import_has_a_reason():
    bad = _needless_lazy_imports()
    assert not bad, f"{len(bad)} imports inside functions without a reason (move them to the top of the module):\n" + "\n".join(bad)
    # The EXPLICIT list can only shrink: an exception whose import is gone (moved to the top, deleted) must leave it.
    _, statements, _ = _heavy_loads()
    present = {(m, st.function, st.module) for m, stmts in statements.items() for st in stmts if st.function is not None}
    assert set(EXPLICIT) <= present, set(EXPLICIT) - present


def test_the_check_sees_a_needless_lazy_import(tmp_path):
    """A probe package: lazy imports of torch, of a module that imports pybullet at the top, and of a module that loads
    torch through another are justified; a lazy import of json, or of torch where the module already loads it, is not."""
    write_package(tmp_path, "probe", {
        "light": "import json\n",
        "sim": "import pybullet\n",
        "model": "from probe import net\n",
        "net": "import torch.nn\n",
        "user": ("def a():\n    import torch\n\n"
                 "def b():\n    from probe.sim import X\n\n"
                 "def c():\n    from probe import model\n\n"
                 "def d():\n    import json\n\n"
                 "def e():\n    from probe.light import Y\n"),
        "heavy_user": "import torch\n\n\ndef f():\n    import torch.nn\n",
    })
    bad = _needless_lazy_imports(tmp_path, ("probe",), explicit={})
    assert bad == ["probe/heavy_user.py:5 (f) imports torch.nn", "probe/user.py:11 (d) imports json",
                   "probe/user.py:14 (e) imports probe.light"], bad
    assert _needless_lazy_imports(tmp_path, ("probe",), explicit={("probe.user", "d", "json"): "a reason"}) == [bad[0], bad[2]]


def test_cli_start_up_loads_no_heavy_package():
    """``coiler --help`` and a one-line bad-input error (an unknown task) import every command module, and none of the
    heavy packages (measured in a fresh interpreter: what sys.modules holds after the CLI returns)."""
    probe = (
        "import sys, json\n"
        "from coiler.cli import main\n"
        "for argv in (['--help'], ['run', '--task', 'no_such_task']):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"print(json.dumps(sorted(m for m in {sorted(HEAVY)!r} if m in sys.modules)))\n"
    )
    proc = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == [], proc.stdout[-2000:]
    assert "unknown task 'no_such_task'" in proc.stderr and "pybullet build time" not in proc.stdout + proc.stderr

"""The wheel is a working install: built from the sources, installed into a fresh venv outside the checkout, it holds
every file the checkout ships and runs a short trial from an unrelated working directory.

The fresh venv gets coiler only from the wheel (``--no-deps``); its third-party dependencies come from this test
environment's site-packages through a ``.pth`` file, which adds those folders to sys.path without running the
editable-install hooks they contain, so nothing of the checkout is importable there (checked).
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from coiler.core.config import CONFIG_PACKAGE, config_root

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("coiler", "controllers", "perception", "sim_rig")
#: Files of the source packages that are documentation, not part of the install.
NOT_SHIPPED_SUFFIXES = (".md",)

pytestmark = pytest.mark.wheel


def _clean_env() -> dict[str, str]:
    """This environment without what would point Python or coiler at the checkout."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COILER_CONFIGS", "PYTHONHOME", "VIRTUAL_ENV")}


def _build_backend_flags() -> list[str]:
    """Build with this environment's setuptools when it can write wheels itself (>= 70.1; offline, fast), else let pip
    install the backend pyproject.toml asks for."""
    try:
        import setuptools.command.bdist_wheel  # noqa: F401
    except ImportError:
        return []
    return ["--no-build-isolation", "--no-index"]


def _copy_sources(dest: Path) -> None:
    """The files a build needs (a copy, so the build leaves no build/ or egg-info in the checkout)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in PACKAGES + ("configs",):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)


def _expected_wheel_files() -> set[str]:
    """Every shipped file of the checkout, as its path inside the wheel (configs/ lives at coiler/_configs/)."""
    out = set()
    for name in PACKAGES:
        for f in (ROOT / name).rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix not in NOT_SHIPPED_SUFFIXES + (".pyc",):
                out.add(f.relative_to(ROOT).as_posix())
    for f in (ROOT / "configs").rglob("*"):
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
            out.add("coiler/_configs/" + f.relative_to(ROOT / "configs").as_posix())
    return out


def test_config_root_is_the_installed_config_package_or_the_override(monkeypatch, tmp_path):
    """In this (editable) install the config package is the repository's configs/ itself; COILER_CONFIGS overrides it."""
    monkeypatch.delenv("COILER_CONFIGS", raising=False)
    assert CONFIG_PACKAGE == "coiler._configs"
    assert config_root().resolve() == (ROOT / "configs").resolve()
    monkeypatch.setenv("COILER_CONFIGS", str(tmp_path))
    assert config_root() == tmp_path


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv dir, wheel path): the wheel built from a copy of the sources, installed alone into a fresh venv."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    _copy_sources(src)
    dist = base / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", *_build_backend_flags(), "-w", str(dist), str(src)],
                   check=True, cwd=base, env=_clean_env())
    wheels = list(dist.glob("coiler-*.whl"))
    assert len(wheels) == 1, wheels
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", "--no-index",
                    str(wheels[0])], check=True, cwd=base, env=_clean_env())
    purelib = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  check=True, capture_output=True, text=True).stdout.strip())
    outer = [p for p in dict.fromkeys(site.getsitepackages() + [sysconfig.get_paths()["purelib"]]) if Path(p).is_dir()]
    assert not any(Path(p).resolve() == ROOT.resolve() for p in outer)
    (purelib / "_coiler_test_dependencies.pth").write_text("\n".join(outer) + "\n")
    shutil.rmtree(src)  # the installed copy must not lean on the sources it was built from
    return env_dir, wheels[0]


def test_wheel_holds_every_shipped_file(installed):
    _, wheel = installed
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
    missing = sorted(_expected_wheel_files() - names)
    assert not missing, (f"{len(missing)} files of the checkout are not in the wheel, e.g. {missing[:5]} "
                         "(pyproject.toml: [tool.setuptools] packages / package-data)")


def test_installed_wheel_runs_a_trial_outside_the_checkout(installed, tmp_path):
    env_dir, _ = installed
    py, coiler = env_dir / "bin" / "python", env_dir / "bin" / "coiler"
    env = _clean_env()
    proc = subprocess.run(
        [str(py), "-c", "import coiler, controllers, sim_rig; from coiler.core.config import config_root; "
                        "from coiler.predictor.export import MODELS_DIR; "
                        "print(coiler.__file__); print(sim_rig.__file__); print(config_root()); print(MODELS_DIR)"],
        capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for path in proc.stdout.split():
        assert Path(path).resolve().is_relative_to(env_dir.resolve()), f"{path} is not inside the fresh venv"

    runs = tmp_path / "runs"
    summaries = {}
    for controller, duration in (("pignn", "1"), ("fkm", "0.3")):  # the shipped TorchScript and the shipped .npz
        proc = subprocess.run([str(coiler), "run", "--task", "case1", "--controller", controller, "--duration", duration,
                               "--runs", str(runs), "--json"], capture_output=True, text=True, cwd=tmp_path, env=env,
                              timeout=300)
        assert proc.returncode in (0, 1), f"coiler run --controller {controller}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        summaries[controller] = json.loads(proc.stdout.strip().splitlines()[-1])
    for controller, summary in summaries.items():
        assert summary["sim_time_s"] == pytest.approx(float({"pignn": 1, "fkm": 0.3}[controller]), abs=0.11)
        assert 0.0 < summary["task_error_cm"] < 50.0
        assert Path(summary["run_dir"]).resolve().is_relative_to(runs.resolve())
        assert (Path(summary["run_dir"]) / "summary.json").is_file()

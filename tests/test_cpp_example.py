"""examples/cpp builds against the torch wheel's libtorch and predicts what Python predicts (both shipped fibers).

The build (one small .cpp, ~30-40 s) is done once per test session into a temporary folder; set COILER_CPP_BUILD_DIR to
keep and reuse a build folder across sessions. Skipped only where cmake or a C++ compiler is missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from coiler.predictor.inputs_file import read_inputs, write_inputs

ROOT = Path(__file__).resolve().parents[1]
CPP = ROOT / "examples" / "cpp"

CASES = [("pignn_fiber_0p6.pt", "fiber_0p6_case1_s0.txt"), ("pignn_fiber_1p0.pt", "fiber_1p0_case4_s0.txt")]


@pytest.fixture(scope="session")
def cpp_binary(tmp_path_factory) -> Path:
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed: the C++ example cannot be configured")
    if not any(shutil.which(c) for c in (os.environ.get("CXX", ""), "g++", "c++", "clang++") if c):
        pytest.skip("no C++ compiler (g++/c++/clang++) on PATH")
    build = Path(os.environ["COILER_CPP_BUILD_DIR"]) if os.environ.get("COILER_CPP_BUILD_DIR") else tmp_path_factory.mktemp("cpp_build")
    subprocess.run(["cmake", "-S", str(CPP), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                    f"-DCMAKE_PREFIX_PATH={torch.utils.cmake_prefix_path}"], check=True, capture_output=True, text=True)
    res = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return build / "coiler_predict"


def _run(binary: Path, model: Path, inputs: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary), str(model), str(inputs), *extra], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("model_name,inputs_name", CASES)
def test_cpp_outputs_match_python(cpp_binary, model_name, inputs_name):
    from coiler.predictor import load_predictor

    model = ROOT / "coiler" / "models" / model_name
    inputs = CPP / "data" / inputs_name
    res = _run(cpp_binary, model, inputs, "--iterations", "0")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    torch.set_num_threads(1)
    p = load_predictor(model)
    assert (out["N"], out["d"], out["m"], out["n_u"]) == (p.N, p.d, p.m, p.n_u)
    histories, controls = read_inputs(inputs)
    assert len(out["cases"]) == len(histories) >= 5
    moving = 0.0
    for case, h, u in zip(out["cases"], histories, controls):
        v, J = p.jacobian(h, u)
        v_cpp = np.asarray(case["velocities_m_s"]).reshape(p.N, p.d)
        J_cpp = np.asarray(case["jacobian"]).reshape(p.N * p.d, p.n_u)
        np.testing.assert_allclose(v_cpp, v, rtol=0, atol=1e-6)
        np.testing.assert_allclose(J_cpp, J, rtol=0, atol=1e-6)
        moving = max(moving, float(np.abs(v).max()))
    assert moving > 1e-3  # recorded mid-motion: the comparison is not between two zero fields


def test_cpp_refuses_inputs_of_another_layout(cpp_binary, tmp_path):
    h, u = read_inputs(CPP / "data" / CASES[0][1])
    bad = tmp_path / "short_history.txt"
    write_inputs(bad, h[:, 1:], u)  # m = 1 history: the model wants m + 1 = 3 states
    res = _run(cpp_binary, ROOT / "coiler" / "models" / CASES[0][0], bad, "--iterations", "0")
    assert res.returncode == 2
    assert res.stdout == "" and len(res.stderr.strip().splitlines()) == 1
    assert "the model wants (3, 13, 2, 3)" in res.stderr


def test_cpp_refuses_a_file_that_is_not_a_model(cpp_binary, tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip archive")
    res = _run(cpp_binary, junk, CPP / "data" / CASES[0][1], "--iterations", "0")
    assert res.returncode == 2
    assert "not a TorchScript model file" in res.stderr and len(res.stderr.strip().splitlines()) == 1

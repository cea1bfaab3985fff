"""Self-contained model files: TorchScript (.pt) for the loop and C++, torch.export (.pt2) as the successor.

The TorchScript file holds the weights, the normalisation buffers and the metadata (``metadata.json``,
stored both as an extra file in the archive and as the module attribute ``metadata_json``), so it is
readable with nothing but torch — from Python::

    m = torch.jit.load("pignn_fiber_0p6.pt"); meta = json.loads(m.metadata_json)
    v = m(history, control); v, J = m.predict_with_jacobian(history, control)

or C++ (``torch::jit::load``, ``module.attr("metadata_json").toStringRef()``,
``module.get_method("predict_with_jacobian")({h, u})``). history: (m+1, N, d) float32 metres, table
frame, oldest first; control: (n_u,) in the dataset's control layout; output m/s.

TorchScript is deprecated in torch 2.13 and each of ``jit.script/save/load`` emits a DeprecationWarning.
It is still the only format that carries several methods and loads in C++ without a compile step, so
we keep it and silence exactly those warnings (category DeprecationWarning, message starting with
"`torch.jit.") around our own calls — nothing else is filtered. The .pt2 (``torch.export``) artefact
holds one program: (history, control) → (velocities, Jacobian).
"""

from __future__ import annotations

import contextlib
import copy
import json
import warnings
from pathlib import Path

import numpy as np
import torch

from coiler.core.errors import DataError, UnknownNameError
from coiler.predictor.dataset import DatasetMeta
from coiler.predictor.manifest import MODELS_DIR, verify
from coiler.predictor.model import PIGNN, count_parameters
from coiler.predictor.structured import StructuredModel

MODEL_FORMAT = "coiler-pignn"
MODEL_FORMAT_VERSION = 1


@contextlib.contextmanager
def quiet_jit():
    """Silence only torch.jit's own deprecation notices (see the module docstring for why)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`torch\.jit\.", category=DeprecationWarning)
        yield


def make_metadata(model: PIGNN, meta: DatasetMeta, config: dict, info: dict) -> dict:
    """The metadata written into a model file."""
    return {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION,
        "N": model.N, "d": model.d, "m": model.m, "n_u": model.n_u, "dt_s": model.dt_s,
        "units": {"history": "m", "control": list(meta.control_names), "output": "m/s", "jacobian": "(m/s) per control unit"},
        "frames": f"keypoints and control in the {meta.control_frame} frame (origin on the table surface, z up); "
                  "history oldest first; keypoint 0 .. N-1 from the fixed end to the driven end",
        "shapes": {"history": [model.m + 1, model.N, model.d], "control": [model.n_u], "velocities": [model.N, model.d],
                   "jacobian": [model.N * model.d, model.n_u]},
        "fixed_nodes": list(meta.fixed_nodes),
        "control_layout": list(meta.control_layout),
        "control_names": list(meta.control_names),
        # the data's physics layout (empty: none / equal spacing), so a trained file can be rebuilt exactly (coiler adapt)
        "gravity_m_s2": list(meta.gravity_m_s2),
        "rest_lengths_m": list(meta.rest_lengths_m),
        "jacobian": "exact: control-affine head v = f(X) + G(X) u, J = G (row index = node*d + axis)",
        "fiber": meta.fiber,
        "training_command": info.get("command", ""),
        "dataset_sha256": info.get("dataset_sha256", ""),
        "dataset_source": meta.source,
        "dataset_perception": meta.perception,
        "config": config,
        "n_parameters": count_parameters(model),
        "best_val_cm": info.get("best_val_cm"),
        "physics_loss": bool(config.get("training", {}).get("physics", {}).get("enabled", True)),
        **_structure_metadata(model),
        "torch_version": torch.__version__,
    }


def _structure_metadata(model) -> dict:
    """A structured model's file says so (``variant``) and carries its identified rod parameters; a PIGNN's file is
    unchanged (its variant follows from ``physics_loss``)."""
    if not isinstance(model, StructuredModel):
        return {}
    n = int(getattr(model.rod, "substeps", 1))
    jac = "exact: rod step (linearly implicit, affine in u given the history) + control-affine residual head" if n == 1 else \
        f"rod: {n} sub-steps, forward differences of the composite step; residual: exact (control-affine head)"
    return {"variant": "structured", "rod_theta": model.rod.theta_dict(), "rod_surface": model.rod.surface,
            "rod_substeps": n, "jacobian": jac}


def export_torchscript(model: PIGNN, metadata: dict, path: Path | str) -> Path:
    """Script ``model`` and save it with its metadata as one file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    m = copy.deepcopy(model).eval()
    m.metadata_json = json.dumps(metadata, sort_keys=True)
    with quiet_jit():
        scripted = torch.jit.script(m)
        torch.jit.save(scripted, str(path), _extra_files={"metadata.json": m.metadata_json})
    return path


class _WithJacobian(torch.nn.Module):
    def __init__(self, model: PIGNN):
        super().__init__()
        self.model = model

    def forward(self, history: torch.Tensor, control: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model.predict_with_jacobian(history, control)


def export_pt2(model: PIGNN, metadata: dict, path: Path | str) -> Path:
    """torch.export program (history, control) → (velocities, Jacobian), static shapes, metadata as an extra file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    wrapper = _WithJacobian(copy.deepcopy(model).eval()).eval()
    example = (torch.zeros(model.m + 1, model.N, model.d), torch.zeros(model.n_u))
    program = torch.export.export(wrapper, example)
    torch.export.save(program, str(path), extra_files={"metadata.json": json.dumps(metadata, sort_keys=True)})
    return path


# ------------------------------------------------------------------------------------------ loading
def read_metadata(path: Path | str) -> dict:
    """Metadata of a TorchScript model file, without building the predictor."""
    return _load(Path(path))[1]


def _load(path: Path):
    if not path.is_file():
        raise DataError(f"{path}: model file not found")
    verify(path)  # a file of a folder with a manifest (the shipped models) must match its sha256 before it is run
    extra = {"metadata.json": ""}
    try:
        with quiet_jit():
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception as err:  # noqa: BLE001 — torch raises many types for a bad archive
        raise DataError(f"{path}: not a TorchScript model file (corrupt or another format: {type(err).__name__})") from None
    try:
        meta = json.loads(extra["metadata.json"] or "{}")
    except json.JSONDecodeError:
        raise DataError(f"{path}: model metadata is not valid JSON") from None
    if meta.get("format") != MODEL_FORMAT:
        raise DataError(f"{path}: foreign TorchScript file (no {MODEL_FORMAT} metadata)")
    if int(meta.get("format_version", -1)) != MODEL_FORMAT_VERSION:
        raise DataError(f"{path}: model format_version {meta.get('format_version')} not supported (expected {MODEL_FORMAT_VERSION})")
    for key in ("N", "d", "m", "n_u", "dt_s"):
        if key not in meta:
            raise DataError(f"{path}: model metadata lacks '{key}'")
    return module, meta


class TorchScriptPredictor:
    """A `coiler.core.interfaces.Predictor` over a TorchScript PIGNN file (numpy in/out, float64 ok).

    predict(history (m+1, N, d) m, control (n_u,)) → velocities (N, d) m/s;
    jacobian(history, control) → (f0 (N, d) = predict(history, control), J (N*d, n_u)), so that the MPC's
    X(k+1) = X(k) + Δt (f0 + J (u − control)) is exact in u (control-affine model).
    Histories longer than m+1 are cut to their last m+1 states. Inference runs without autograd.
    """

    def __init__(self, module, metadata: dict, path: Path):
        self.module = module
        self.metadata = metadata
        self.path = path
        self.N, self.d, self.m, self.n_u = int(metadata["N"]), int(metadata["d"]), int(metadata["m"]), int(metadata["n_u"])
        self.dt_s = float(metadata["dt_s"])

    def _inputs(self, history: np.ndarray, control: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        h = np.asarray(history, dtype=np.float32)
        if h.ndim != 3 or h.shape[1:] != (self.N, self.d) or h.shape[0] < self.m + 1:
            raise ValueError(f"history must be (>= {self.m + 1}, {self.N}, {self.d}), got {h.shape}")
        u = np.asarray(control, dtype=np.float32).reshape(-1)
        if u.shape[0] != self.n_u:
            raise ValueError(f"control must have {self.n_u} entries, got {u.shape[0]}")
        return torch.from_numpy(np.ascontiguousarray(h[-(self.m + 1):])), torch.from_numpy(u)

    def warm_up(self, calls: int = 3) -> None:
        """Run a few predictions on a straight fiber so TorchScript's profiling executor optimises the graph at set-up
        (measured in the loop: the first ticks' predict took up to 28 ms against a 1.4 ms median)."""
        s = np.linspace(0.0, 1.0, self.N)[:, None] * np.eye(self.d)[:1]
        h = np.repeat(0.3 * s[None], self.m + 1, axis=0)
        for _ in range(calls):
            self.jacobian(h, np.zeros(self.n_u))
            self.predict(h, np.zeros(self.n_u))

    def predict(self, history: np.ndarray, control: np.ndarray) -> np.ndarray:
        h, u = self._inputs(history, control)
        with torch.no_grad():
            return self.module(h, u).double().numpy()

    def jacobian(self, history: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, u = self._inputs(history, control)
        with torch.no_grad():
            v, J = self.module.predict_with_jacobian(h, u)
        return v.double().numpy(), J.double().numpy()

    def batched(self, history: torch.Tensor, control: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Batched torch call (for evaluation): (B, m+1, N, d), (B, n_u) → (B, N, d), (B, N*d, n_u)."""
        with torch.no_grad():
            return self.module.batched(history.to(torch.float32), control.to(torch.float32))


def load_predictor(path: Path | str, expect_N: int | None = None, expect_d: int | None = None,
                   expect_dt_s: float | None = None, expect_n_u: int | None = None) -> TorchScriptPredictor:
    """Load a model file as a Predictor, checking it fits the caller's layout (one-line `DataError` if not)."""
    path = Path(path)
    module, meta = _load(path)
    checks = (("N", expect_N, "keypoints"), ("d", expect_d, "dimensions"), ("n_u", expect_n_u, "control inputs"))
    for key, want, what in checks:
        if want is not None and int(meta[key]) != int(want):
            raise DataError(f"{path}: model is built for {key} = {meta[key]} {what}, expected {want}")
    if expect_dt_s is not None and abs(float(meta["dt_s"]) - float(expect_dt_s)) > 1e-9:
        raise DataError(f"{path}: model is built for dt_s = {meta['dt_s']} s, expected {expect_dt_s} s")
    try:
        with quiet_jit():  # freezing folds the weights into the graph: ~25 % faster per call, same numbers
            module = torch.jit.freeze(module.eval(), preserved_attrs=["predict_with_jacobian", "batched"])
    except Exception as err:  # noqa: BLE001
        raise DataError(f"{path}: model lacks the PIGNN methods (forward, predict_with_jacobian, batched): {type(err).__name__}") from None
    probe_outputs(module, meta, path)
    return TorchScriptPredictor(module, meta, path)


def probe_outputs(module, meta: dict, path: Path) -> None:
    """Call every method once on a zero input and check the outputs' shapes and finiteness against the metadata.

    A file whose metadata promises (N, d, n_u) but whose network returns something else is refused at load,
    in every command, instead of failing (or silently misbehaving) in the middle of a run.
    """
    N, d, m, n_u = int(meta["N"]), int(meta["d"]), int(meta["m"]), int(meta["n_u"])
    h, u = torch.zeros(m + 1, N, d), torch.zeros(n_u)
    want = {"forward": [(N, d)], "predict_with_jacobian": [(N, d), (N * d, n_u)], "batched": [(1, N, d), (1, N * d, n_u)]}
    for name, shapes in want.items():
        try:
            with torch.no_grad():
                if name == "forward":
                    out = (module(h, u),)
                elif name == "predict_with_jacobian":
                    out = tuple(module.predict_with_jacobian(h, u))
                else:
                    out = tuple(module.batched(h[None], u[None]))
        except Exception as err:  # noqa: BLE001 — any failure of a probe call means the file is not a usable model
            raise DataError(f"{path}: model's {name}() fails on a zero input of the shapes in its metadata "
                            f"({type(err).__name__})") from None
        got = [tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__ for t in out]
        if got != shapes:
            raise DataError(f"{path}: model's {name}() returns shapes {got}, its metadata (N={N}, d={d}, n_u={n_u}) "
                            f"needs {shapes}")
        if not all(bool(torch.isfinite(t).all()) for t in out):
            raise DataError(f"{path}: model's {name}() returns NaN/inf on a zero input")


def default_model_path(fiber_name: str, variant: str = "pignn") -> Path:
    """The shipped model for a fiber: coiler/models/<variant>_<fiber>.pt (variant 'pignn' or 'no_physics')."""
    path = MODELS_DIR / f"{variant}_{fiber_name}.pt"
    if not path.is_file():
        known = sorted(p.stem for p in MODELS_DIR.glob("*.pt"))
        raise UnknownNameError(f"no shipped model '{path.name}': have {', '.join(known) or '(none)'}")
    return path

"""Real recordings in: tracked marker positions (an .npz) → a `coiler-fiber-dataset` (`coiler import`).

Input ``.npz``: ``positions_m`` (F, T, N, d) float, metres, markers ordered along the cable; ``rate_hz`` (scalar);
optional ``file_ids`` (F,) — the recordings' names at the source (kept as trajectory names ``rec_<id>`` and the
attribute ``file_id``).

What the conversion decides, and why:
- **Controls** are the driven markers' velocities: for every driven marker k, u_k(t) = (x_k(t+1) − x_k(t))/Δt at the
  model rate (control_layout kind ``marker_velocity``, d inputs per marker, n_u = d × number of driven markers), so the
  model's integration X(t+1) = X(t) + Δt·Ẋ reproduces the driven markers exactly. The last row is unused (0).
- **Driven set per recording**: ``driven`` names the layout's candidate driven markers (negative = from the end).
  Adjacent ones form an *end* (e.g. 0,1 and N−2,N−1). In each recording an end whose markers all stay within
  ``still_tol_m`` of their first position is recorded as held still (``auto``, the default), or the recording's
  driven markers are given explicitly (``per_recording``: {file_id: [markers]}); the trajectory attribute
  ``driven_nodes`` keeps the result. Every layout marker keeps its measured velocity as control (a still end is a
  driven end at ≈ 0 velocity, so one model serves all recordings); a marker *declared* still that moves more than
  ``still_tol_m`` is refused, and so is a ``fixed`` marker that does.
- **Rest lengths** come from the data: per recording the median over time of each segment's length (trajectory
  attribute), and over all recordings the median of those (root ``rest_lengths_m``). Irregular spacing is kept as
  it is; a polyline of implausible length (e.g. millimetres given as metres) is refused.
- **Resampling** is explicit: to ``rate_hz_out`` (default 10 Hz, the loop's control period: the MPC and the shipped
  predictors run at Δt = 0.1 s, and a model must run at the loop's rate). An integer ratio keeps every k-th sample
  (no filtering: the source's markers are smooth at 100 Hz); otherwise linear interpolation on the new time grid.
  Upsampling is refused.
- **Physical parameters** come from a fiber file (`RecordedFiber`), or the dataset's fiber is marked
  ``"physical": "unknown"`` — the physics loss then refuses to train (never a silent default).
- **Split**: ``seeded`` (70/15/15 by recording), ``train``/``val``/``test`` (every recording in one part), or a JSON
  file {"train": [file ids], "val": [...], "test": [...]} naming every recording.
Any defect is a one-line `DataError` / `ConfigError` naming the file and field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pydantic import Field, model_validator

from coiler.core.config import StrictModel, read_yaml, validate
from coiler.core.errors import ConfigError, DataError
from coiler.core.rod_material import rod_material
from coiler.predictor.dataset import MARKER_VELOCITY, DatasetMeta, Trajectory, check_rest_lengths, split_names

DEFAULT_RATE_HZ = 10.0  # the loop's control rate (configs/controllers/mpc.yaml dt_s = 0.1)
DEFAULT_STILL_TOL_M = 0.02  # an end held still moves less than this (DEFORM DLO1: ≤ 16 mm at the inner end marker)
MAX_SPEED_M_S = 20.0  # faster markers are a unit or tracking error (a gripper moves ≲ 1 m/s)
G_UP = 9.80665


class RecordedFiber(StrictModel):
    """A fiber file for real recordings: the cable's physical parameters (SI), as far as they are known.

    Give either EI and ρA directly, or E, ρ and the diameter (a solid round section). ``estimated`` says the values
    are guesses or identified, not measured (it travels into the dataset and the model files).
    """

    name: str = Field(min_length=1, description="the cable's name")
    length_m: float | None = Field(default=None, gt=0.0, description="nominal length; default: measured from the data")
    bending_stiffness_nm2: float | None = Field(default=None, gt=0.0, description="EI, N·m²")
    mass_per_length_kg_m: float | None = Field(default=None, gt=0.0, description="ρA, kg/m")
    youngs_modulus_pa: float | None = Field(default=None, gt=0.0)
    density_kg_m3: float | None = Field(default=None, gt=0.0)
    diameter_m: float | None = Field(default=None, gt=0.0)
    friction: float = Field(default=0.0, ge=0.0, description="Coulomb friction against a support (0: hanging in air)")
    estimated: bool = Field(default=True, description="true: the values are guesses/identified, not measurements")
    notes: str = ""

    @model_validator(mode="after")
    def _complete(self) -> RecordedFiber:
        direct = self.bending_stiffness_nm2 is not None and self.mass_per_length_kg_m is not None
        material = None not in (self.youngs_modulus_pa, self.density_kg_m3, self.diameter_m)
        if not (direct or material):
            raise ValueError("give bending_stiffness_nm2 and mass_per_length_kg_m, or youngs_modulus_pa, density_kg_m3 "
                             "and diameter_m (or no fiber file: the parameters are then marked unknown)")
        return self

    def as_dict(self) -> dict:
        out = {k: v for k, v in self.model_dump().items() if v is not None and v != ""}
        if "bending_stiffness_nm2" not in out:
            m = rod_material(out, where=f"fiber '{self.name}'")  # the one fiber → rod mapping
            out["bending_stiffness_nm2"], out["mass_per_length_kg_m"] = m.bending_stiffness_nm2, m.mass_per_length_kg_m
        out["physical"] = "estimated" if self.estimated else "measured"
        return out


def load_fiber(path: Path | str) -> RecordedFiber:
    return validate(RecordedFiber, read_yaml(path), path)


def load_positions(path: Path | str) -> tuple[np.ndarray, float, list[str]]:
    """(positions (F, T, N, d) float64 m, rate_hz, file_ids as strings) from an .npz; defects are one-line errors."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise DataError(f"{path}: not a readable .npz ({type(err).__name__})") from None
    with z:
        for key in ("positions_m", "rate_hz"):
            if key not in z.files:
                raise DataError(f"{path}: missing array '{key}' (have {', '.join(z.files) or 'none'})")
        x = np.asarray(z["positions_m"], dtype=np.float64)
        rate = np.asarray(z["rate_hz"], dtype=np.float64)
        ids = [str(v) for v in np.asarray(z["file_ids"]).reshape(-1)] if "file_ids" in z.files else None
    if x.ndim != 4 or x.shape[-1] not in (2, 3) or x.shape[2] < 2 or x.shape[1] < 2:
        raise DataError(f"{path}: 'positions_m' has shape {x.shape}, expected (F, T >= 2, N >= 2, d = 2 or 3)")
    if not np.all(np.isfinite(x)):
        f, t = (int(v) for v in np.argwhere(~np.isfinite(x))[0][:2])
        raise DataError(f"{path}: 'positions_m' has NaN/inf (first in recording {f} at sample {t})")
    if rate.size != 1 or not (math.isfinite(float(rate.reshape(-1)[0])) and float(rate.reshape(-1)[0]) > 0):
        raise DataError(f"{path}: 'rate_hz' must be one positive number, got {rate.reshape(-1)[:3].tolist()}")
    if ids is None:
        ids = [f"{i:03d}" for i in range(x.shape[0])]
    if len(ids) != x.shape[0] or len(set(ids)) != len(ids):
        raise DataError(f"{path}: 'file_ids' must hold {x.shape[0]} distinct names (one per recording), got {len(ids)}")
    return x, float(rate.reshape(-1)[0]), ids


def parse_nodes(text: str, N: int, what: str) -> list[int]:
    """"0,1,-2,-1" → [0, 1, N−2, N−1] (unique, in range)."""
    try:
        raw = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{what}: expected comma-separated marker indices (negative = from the end), got '{text}'") from None
    nodes = [v + N if v < 0 else v for v in raw]
    bad = [r for r, v in zip(raw, nodes) if not 0 <= v < N]
    if bad:
        raise ConfigError(f"{what}: marker {bad[0]} outside 0..{N - 1} (or -{N}..-1)")
    if len(set(nodes)) != len(nodes):
        raise ConfigError(f"{what}: marker listed twice in '{text}'")
    return nodes


def end_groups(nodes: list[int]) -> list[list[int]]:
    """Driven markers grouped into ends (runs of adjacent indices): [0, 1, 11, 12] → [[0, 1], [11, 12]]."""
    out: list[list[int]] = []
    for n in sorted(nodes):
        if out and n == out[-1][-1] + 1:
            out[-1].append(n)
        else:
            out.append([n])
    return out


def resample(x: np.ndarray, rate_in: float, rate_out: float) -> np.ndarray:
    """(T, N, d) at rate_in → at rate_out: every k-th sample for an integer ratio k, else linear interpolation."""
    ratio = rate_in / rate_out
    k = round(ratio)
    if abs(ratio - k) < 1e-9:
        return x[::k].copy()
    t_in = np.arange(x.shape[0]) / rate_in
    t_out = np.arange(0.0, t_in[-1] + 1e-12, 1.0 / rate_out)
    flat = x.reshape(x.shape[0], -1)
    return np.stack([np.interp(t_out, t_in, flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape((len(t_out),) + x.shape[1:])


def _max_displacement(x: np.ndarray, nodes: list[int]) -> float:
    return float(np.linalg.norm(x[:, nodes] - x[:1, nodes], axis=-1).max())


def _split(spec: str, ids: list[str], names: list[str], seed: int, where: str) -> dict[str, list[str]]:
    if spec == "seeded":
        return split_names(names, seed)
    if spec in ("train", "val", "test"):
        return {p: (list(names) if p == spec else []) for p in ("train", "val", "test")}
    path = Path(spec)
    if not path.is_file():
        raise ConfigError(f"--split: expected seeded, train, val, test or a JSON file, got '{spec}' (no such file)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        parts = {p: [str(v) for v in doc.get(p, [])] for p in ("train", "val", "test")}
    except (OSError, ValueError, AttributeError, TypeError) as err:
        raise ConfigError(f"{path}: expected a JSON object {{'train': [file ids], 'val': [...], 'test': [...]}} ({type(err).__name__})") from None
    by_id = dict(zip(ids, names))
    listed = [v for p in parts.values() for v in p]
    unknown = [v for v in listed if v not in by_id]
    if unknown:
        raise ConfigError(f"{path}: file id '{unknown[0]}' is not a recording of {where}")
    missing = [i for i in ids if i not in listed]
    if missing or len(listed) != len(set(listed)):
        raise ConfigError(f"{path}: every recording must be in exactly one part (first missing/duplicate: "
                          f"'{(missing or [v for v in listed if listed.count(v) > 1])[0]}')")
    return {p: sorted(by_id[v] for v in vals) for p, vals in parts.items()}


def convert(positions: np.ndarray, rate_hz: float, file_ids: list[str], driven: list[int], *, where: str,
            rate_hz_out: float = DEFAULT_RATE_HZ, fixed: list[int] | None = None, fiber: dict | None = None,
            name: str = "recording", per_recording: dict[str, list[int]] | None = None, split: str = "seeded",
            seed: int = 0, still_tol_m: float = DEFAULT_STILL_TOL_M, command: str = "",
            gravity_m_s2: tuple[float, ...] | None = None) -> tuple[DatasetMeta, dict[str, Trajectory], dict[str, list[str]]]:
    """Recordings → (meta, trajectories, split) ready for `write_dataset` (see the module docstring)."""
    F, T, N, d = positions.shape
    fixed = list(fixed or [])
    if not driven:
        raise ConfigError("--driven: at least one driven marker is needed")
    if set(fixed) & set(driven):
        raise ConfigError(f"--fixed: marker {sorted(set(fixed) & set(driven))[0]} is also in --driven")
    if not (rate_hz_out > 0 and math.isfinite(rate_hz_out)):
        raise ConfigError(f"--rate-hz: must be a positive number, got {rate_hz_out}")
    if rate_hz_out > rate_hz * (1 + 1e-9):
        raise ConfigError(f"--rate-hz {rate_hz_out:g}: above the recording's {rate_hz:g} Hz ({where}); upsampling is refused")
    dt = 1.0 / rate_hz_out
    ends = end_groups(driven)
    per_recording = per_recording or {}
    unknown = [k for k in per_recording if k not in file_ids]
    if unknown:
        raise ConfigError(f"--driven-per-recording: file id '{unknown[0]}' is not a recording of {where}")
    layout = [{"node": int(n), "inputs": list(range(k * d, (k + 1) * d)), "kind": MARKER_VELOCITY} for k, n in enumerate(driven)]
    axes = "xyz"[:d]
    control_names = [f"m{n}_v{a}_m_s" for n in driven for a in axes]
    fiber_dict = dict(fiber) if fiber else {"name": name, "physical": "unknown"}
    trajs: dict[str, Trajectory] = {}
    rests = []
    for f in range(F):
        fid = file_ids[f]
        tag = f"{where}: recording '{fid}'"
        x = resample(positions[f], rate_hz, rate_hz_out)
        if x.shape[0] < 2:
            raise DataError(f"{tag}: fewer than 2 samples at {rate_hz_out:g} Hz")
        seg = np.linalg.norm(np.diff(x, axis=1), axis=-1)  # (T', N-1)
        rest = np.median(seg, axis=0)
        check_rest_lengths(rest, N, f"{tag}: median segment lengths")
        speed = np.linalg.norm(np.diff(positions[f], axis=0), axis=-1).max() * rate_hz
        if speed > MAX_SPEED_M_S:
            raise DataError(f"{tag}: a marker moves at {speed:.3g} m/s (> {MAX_SPEED_M_S:g}): wrong units or a tracking swap")
        for n in fixed:
            moved = _max_displacement(x, [n])
            if moved > still_tol_m:
                raise DataError(f"{tag}: 'fixed' marker {n} moves {moved * 1000:.1f} mm (> {still_tol_m * 1000:.0f} mm)")
        if fid in per_recording:
            active = [v + N if v < 0 else v for v in per_recording[fid]]
            if not set(active) <= set(driven):
                raise ConfigError(f"--driven-per-recording: recording '{fid}' drives {active}, not all in --driven {driven}")
            for n in (n for n in driven if n not in active):
                moved = _max_displacement(x, [n])
                if moved > still_tol_m:
                    raise DataError(f"{tag}: marker {n}, declared still, moves {moved * 1000:.1f} mm (> {still_tol_m * 1000:.0f} mm)")
        else:
            active = [n for end in ends if _max_displacement(x, end) > still_tol_m for n in end]
        u = np.zeros((x.shape[0], len(driven) * d))
        u[:-1] = (np.diff(x[:, driven], axis=0) / dt).reshape(x.shape[0] - 1, -1)
        pose = np.zeros((x.shape[0], len(driven), 7))
        pose[:, :, :d] = x[:, driven]
        pose[:, :, 6] = 1.0
        rests.append(rest)
        trajs[f"rec_{fid}"] = Trajectory(keypoints_m=x, keypoints_true_m=x.copy(), controls=u, gripper_pose=pose,
                                         fiber=fiber_dict, file_id=fid, driven_nodes=tuple(sorted(active)),
                                         rest_lengths_m=tuple(float(v) for v in rest),
                                         resampled_from_hz=None if rate_hz_out == rate_hz else float(rate_hz))
    rest_all = np.median(np.stack(rests), axis=0)
    fiber_dict.setdefault("length_m", round(float(rest_all.sum()), 4))
    if gravity_m_s2 is None:
        gravity_m_s2 = (0.0,) * (d - 1) + (-G_UP,) if d == 3 else ()
    meta = DatasetMeta(N=N, d=d, n_u=len(driven) * d, dt_s=dt, fixed_nodes=tuple(fixed), control_layout=tuple(layout),
                       control_names=tuple(control_names), control_frame="recording", fiber=fiber_dict, seed=seed,
                       command=command, source="recording", perception="motion capture (markers as recorded)",
                       rest_lengths_m=tuple(float(v) for v in rest_all), gravity_m_s2=tuple(gravity_m_s2))
    names = list(trajs)
    return meta, trajs, _split(split, file_ids, names, seed, where)


HELD_OUT_SUFFIX = "_eval"  # dlo<k>_eval.npz: the source's evaluation recordings (DEFORM's own test set)


def check_held_out(path: Path | str, split: str) -> None:
    """A file of the source's evaluation recordings (stem ending in ``_eval``) is a test set: it imports only as
    ``--split test``, so no part of it can be trained or tuned on (`coiler train` never reads a test split)."""
    if Path(path).stem.endswith(HELD_OUT_SUFFIX) and split != "test":
        raise ConfigError(f"{path}: the source's evaluation recordings are the test set: import them with --split test "
                          f"(never train or tune on them), not --split {split}")


def load_per_recording(path: Path | str) -> dict[str, list[int]]:
    """A JSON {file_id: [driven markers]} file."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        return {str(k): [int(v) for v in vals] for k, vals in doc.items()}
    except (OSError, ValueError, AttributeError, TypeError) as err:
        raise ConfigError(f"{path}: expected a JSON object {{file_id: [driven marker indices]}} ({type(err).__name__})") from None

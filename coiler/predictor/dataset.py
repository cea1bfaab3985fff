"""The fiber-dynamics dataset: a documented, versioned HDF5 format, its validation, and a numpy converter.

Format ``coiler-fiber-dataset``, ``format_version`` 1 (HDF5 via h5py; SI units, table frame):

Root attributes
    format = "coiler-fiber-dataset", format_version = 1
    N (keypoints), d (2 or 3), n_u (control inputs), dt_s (sample period)
    fixed_nodes: int array — keypoints that never move (e.g. [0], the clip)
    control_layout: JSON list of {"node": int, "inputs": [int, ...], "kind": str} — which keypoint each group
        of control inputs drives (planar gripper: [{"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"}])
    control_names: JSON list of n_u names (e.g. ["vx_m_s", "vy_m_s", "wz_rad_s"]); control_frame: str
    fiber: JSON of the nominal fiber (FiberConfig fields or a free dict); seed: int; command: str (what made it)
    source: "synthetic" | "sim_rig" | "numpy" | ...; perception: how keypoints_m were obtained
Group ``trajectories/<name>`` (one per trajectory, T_i samples each, T_i >= 2)
    keypoints_m       (T, N, d) float — keypoints as perceived (the model's input)
    keypoints_true_m  (T, N, d) float — ground-truth keypoints (equal to keypoints_m for real recordings)
    controls          (T, n_u) float  — control applied from sample t to t+1 (the last row is unused)
    gripper_pose      (T, G, 7) float — pose of each driven node's tool: position (3) + quaternion xyzw (4)
    keypoint_confidence (T, N) float in [0, 1], optional — the sensor's per-marker confidence (0: the marker was
                      hidden and keypoints_m holds the tracker's estimate); absent = all 1
    attrs: fiber (JSON of this trajectory's actual fiber parameters, may differ from the nominal one);
           rollout (optional str): trajectories cut from one recording (e.g. at a lost sensor frame) share it
Group ``split`` — datasets ``train``, ``val``, ``test``: trajectory names (70/15/15 by trajectory; all
trajectories of one rollout in the same part).

The optional fields were added without a version bump: files without them read as before, and a reader that
does not know them ignores them.

Optional fields for real recordings (`coiler import`, `coiler.predictor.recordings`; still format_version 1):
    root attribute rest_lengths_m: (N−1,) float — rest length of each segment i..i+1 (irregular marker spacing is
        first-class: the physics residual and the model use these instead of assuming equal spacing); validated:
        positive, finite, N−1 of them, total length 1 cm .. 20 m (a polyline of 1 000 m is millimetres given as metres).
    root attribute gravity_m_s2: (d,) float — gravity in the data frame (e.g. [0, 0, −9.81] for z up); absent = the
        planar table cell (gravity normal to the plane, taken by the table).
    control_layout kind "marker_velocity": the group's inputs ARE the driven marker's velocity (d values, m/s, the
        forward difference of its recorded positions at dt_s), so X_node(t+1) = X_node(t) + dt_s·u exactly.
    fiber: {"physical": "unknown", ...} when no fiber file was given: the physics loss then refuses to run
        (`coiler.predictor.physics_loss.RodParams.from_fiber`), nothing is silently defaulted.
    trajectory attributes file_id (str, the recording's name at the source), driven_nodes (JSON int list: the layout's
        nodes that were actively driven in this recording; the others were held still, verified at import),
        rest_lengths_m (JSON (N−1,) list: this recording's own median segment lengths), resampled_from_hz (float).

Every violation is raised as a one-line `DataError` naming the file, the element and the rule.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coiler.core.errors import DataError

FORMAT = "coiler-fiber-dataset"
FORMAT_VERSION = 1
PLANAR_TWIST = [{"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"}]
PLANAR_CONTROL_NAMES = ["vx_m_s", "vy_m_s", "wz_rad_s"]
MARKER_VELOCITY = "marker_velocity"  # control_layout kind: the inputs are the driven marker's own velocity (m/s)


@dataclass(frozen=True)
class DatasetMeta:
    """What a dataset (and a model trained on it) is about: layout, sampling, provenance."""

    N: int
    d: int
    n_u: int
    dt_s: float
    fixed_nodes: tuple[int, ...]
    control_layout: tuple[dict, ...]
    control_names: tuple[str, ...]
    control_frame: str = "table"
    fiber: dict = field(default_factory=dict)
    seed: int = 0
    command: str = ""
    source: str = "numpy"
    perception: str = "unknown"
    rest_lengths_m: tuple[float, ...] = ()  # () = not given (equal spacing assumed by older consumers)
    gravity_m_s2: tuple[float, ...] = ()  # () = planar table cell

    @property
    def driven_nodes(self) -> tuple[int, ...]:
        return tuple(int(g["node"]) for g in self.control_layout)


@dataclass(frozen=True)
class Trajectory:
    """One recorded trajectory (see the module docstring for shapes)."""

    keypoints_m: np.ndarray
    keypoints_true_m: np.ndarray
    controls: np.ndarray
    gripper_pose: np.ndarray
    fiber: dict = field(default_factory=dict)
    keypoint_confidence: np.ndarray | None = None
    rollout: str = ""
    file_id: str = ""
    driven_nodes: tuple[int, ...] | None = None  # None: every node of the layout was driven
    rest_lengths_m: tuple[float, ...] | None = None
    resampled_from_hz: float | None = None

    def confidence(self) -> np.ndarray:
        """(T, N) per-marker confidence (all 1 when the recording has none)."""
        if self.keypoint_confidence is None:
            return np.ones(self.keypoints_m.shape[:2])
        return self.keypoint_confidence


@dataclass
class FiberDataset:
    """A loaded, validated dataset (everything in memory: 10 000 samples of 13×2 keypoints are ~2 MB)."""

    meta: DatasetMeta
    trajectories: dict[str, Trajectory]
    split: dict[str, list[str]]
    path: Path | None = None
    sha256: str = ""

    def names(self, part: str) -> list[str]:
        """Trajectory names of split ``part`` ('train', 'val', 'test' or 'all')."""
        if part == "all":
            return list(self.trajectories)
        if part not in self.split:
            raise DataError(f"{self.path}: no split '{part}' (have {', '.join(self.split)})")
        return list(self.split[part])

    def n_samples(self, part: str = "all") -> int:
        return sum(len(self.trajectories[n].controls) - 1 for n in self.names(part))


# --------------------------------------------------------------------------------------------- checks
def _check_meta(meta: DatasetMeta, where: str) -> None:
    if meta.d not in (2, 3):
        raise DataError(f"{where}: d must be 2 or 3, got {meta.d}")
    if meta.N < 2:
        raise DataError(f"{where}: N must be >= 2, got {meta.N}")
    if not (meta.dt_s > 0 and math.isfinite(meta.dt_s)):
        raise DataError(f"{where}: dt_s must be a positive number, got {meta.dt_s}")
    for i in meta.fixed_nodes:
        if not 0 <= i < meta.N:
            raise DataError(f"{where}: fixed node {i} outside 0..{meta.N - 1}")
    used: list[int] = []
    for g in meta.control_layout:
        if "node" not in g or "inputs" not in g:
            raise DataError(f"{where}: control_layout entry {g} needs 'node' and 'inputs'")
        if not 0 <= int(g["node"]) < meta.N:
            raise DataError(f"{where}: driven node {g['node']} outside 0..{meta.N - 1}")
        used += [int(k) for k in g["inputs"]]
    if sorted(used) != list(range(meta.n_u)):
        raise DataError(f"{where}: control_layout inputs {sorted(used)} must cover 0..{meta.n_u - 1} exactly once")
    if len(meta.control_names) != meta.n_u:
        raise DataError(f"{where}: control_names has {len(meta.control_names)} names, expected n_u = {meta.n_u}")
    if meta.rest_lengths_m:
        check_rest_lengths(np.asarray(meta.rest_lengths_m, dtype=np.float64), meta.N, f"{where}: rest_lengths_m")
    if meta.gravity_m_s2 and (len(meta.gravity_m_s2) != meta.d or not all(math.isfinite(g) for g in meta.gravity_m_s2)):
        raise DataError(f"{where}: gravity_m_s2 must hold d = {meta.d} finite numbers, got {list(meta.gravity_m_s2)}")
    for g in meta.control_layout:
        if g.get("kind") == MARKER_VELOCITY and len(g["inputs"]) != meta.d:
            raise DataError(f"{where}: control_layout entry {g}: kind '{MARKER_VELOCITY}' needs d = {meta.d} inputs")


MIN_LENGTH_M, MAX_LENGTH_M = 0.01, 20.0  # plausible polyline lengths of a fiber / cable, metres


def check_rest_lengths(rest: np.ndarray, N: int, where: str) -> None:
    """(N−1,) positive finite segment lengths whose sum is a plausible cable length (refuses mm given as m)."""
    if rest.shape != (N - 1,):
        raise DataError(f"{where}: expected {N - 1} segment lengths (N − 1), got shape {rest.shape}")
    if not np.all(np.isfinite(rest)) or np.any(rest <= 0):
        raise DataError(f"{where}: segment lengths must be positive and finite, got {rest.tolist()}")
    total = float(rest.sum())
    if not MIN_LENGTH_M <= total <= MAX_LENGTH_M:
        hint = " (millimetres given as metres?)" if total > MAX_LENGTH_M else " (metres given as kilometres?)"
        raise DataError(f"{where}: polyline length {total:.4g} m outside the plausible {MIN_LENGTH_M}..{MAX_LENGTH_M} m{hint}")


def _check_traj(meta: DatasetMeta, name: str, tr: Trajectory, where: str) -> None:
    N, d, n_u = meta.N, meta.d, meta.n_u
    G = len(meta.control_layout)
    T = tr.keypoints_m.shape[0] if tr.keypoints_m.ndim >= 1 else 0
    expect = {
        "keypoints_m": (tr.keypoints_m, (T, N, d)),
        "keypoints_true_m": (tr.keypoints_true_m, (T, N, d)),
        "controls": (tr.controls, (T, n_u)),
        "gripper_pose": (tr.gripper_pose, (T, G, 7)),
    }
    for key, (arr, shape) in expect.items():
        if arr.shape != shape:
            raise DataError(f"{where}: trajectory '{name}': '{key}' has shape {arr.shape}, expected {shape} (T, N={N}, d={d}, n_u={n_u})")
        if not np.all(np.isfinite(arr)):
            bad = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise DataError(f"{where}: trajectory '{name}': '{key}' has NaN/inf (first at sample {bad})")
    if T < 2:
        raise DataError(f"{where}: trajectory '{name}' has {T} samples, need >= 2")
    c = tr.keypoint_confidence
    if c is not None:
        if c.shape != (T, N):
            raise DataError(f"{where}: trajectory '{name}': 'keypoint_confidence' has shape {c.shape}, expected {(T, N)}")
        if not np.all((c >= 0.0) & (c <= 1.0)):
            raise DataError(f"{where}: trajectory '{name}': 'keypoint_confidence' must lie in [0, 1] (NaN or out of range)")
    if tr.driven_nodes is not None and not set(tr.driven_nodes) <= set(meta.driven_nodes):
        raise DataError(f"{where}: trajectory '{name}': driven_nodes {list(tr.driven_nodes)} not all in the layout's {list(meta.driven_nodes)}")
    if tr.rest_lengths_m is not None:
        check_rest_lengths(np.asarray(tr.rest_lengths_m, dtype=np.float64), N, f"{where}: trajectory '{name}': rest_lengths_m")


def split_names(names: list[str], seed: int, fractions: tuple[float, float, float] = (0.70, 0.15, 0.15),
                groups: dict[str, str] | None = None) -> dict[str, list[str]]:
    """Seeded 70/15/15 split BY TRAJECTORY (a trajectory never straddles two parts); >= 1 each if >= 3 groups.

    groups: optional name -> rollout id; the split is then drawn over rollouts and every trajectory of a rollout
    goes where its rollout goes (pieces of one recording never end up in both training and test).
    """
    groups = groups or {}
    rollouts = sorted({groups.get(n) or n for n in names})
    rng = np.random.default_rng(seed)
    order = [rollouts[i] for i in rng.permutation(len(rollouts))]
    n = len(order)
    n_val = max(1, round(fractions[1] * n)) if n >= 3 else 0
    n_test = max(1, round(fractions[2] * n)) if n >= 3 else 0
    n_train = n - n_val - n_test
    part_of = {r: "train" for r in order[:n_train]}
    part_of.update({r: "val" for r in order[n_train:n_train + n_val]})
    part_of.update({r: "test" for r in order[n_train + n_val:]})
    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for name in names:
        out[part_of[groups.get(name) or name]].append(name)
    return {k: sorted(v) for k, v in out.items()}


# --------------------------------------------------------------------------------------------- io
def write_dataset(path: Path | str, meta: DatasetMeta, trajectories: dict[str, Trajectory], split: dict[str, list[str]] | None = None) -> Path:
    """Validate and write a dataset; returns the path. ``split`` defaults to `split_names` with the meta's seed."""
    import h5py

    path = Path(path)
    where = str(path)
    _check_meta(meta, where)
    if not trajectories:
        raise DataError(f"{where}: no trajectories to write")
    for name, tr in trajectories.items():
        _check_traj(meta, name, tr, where)
    split = split or split_names(list(trajectories), meta.seed, groups={n: t.rollout for n, t in trajectories.items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    # libver="latest": version-2 object headers carry checksums, and fletcher32 checksums every data chunk, so a
    # corrupted file is reported by HDF5 instead of parsed (a zeroed header block of an old-format file made
    # libhdf5 loop forever reading an attribute, found by tests/test_fuzz_inputs.py).
    with h5py.File(path, "w", libver="latest") as h5:
        a = h5.attrs
        a["format"] = FORMAT
        a["format_version"] = FORMAT_VERSION
        a["N"], a["d"], a["n_u"], a["dt_s"] = meta.N, meta.d, meta.n_u, float(meta.dt_s)
        a["fixed_nodes"] = np.asarray(meta.fixed_nodes, dtype=np.int64)
        a["control_layout"] = json.dumps(list(meta.control_layout))
        a["control_names"] = json.dumps(list(meta.control_names))
        a["control_frame"] = meta.control_frame
        a["fiber"] = json.dumps(meta.fiber)
        a["seed"] = int(meta.seed)
        a["command"] = meta.command
        a["source"] = meta.source
        a["perception"] = meta.perception
        if meta.rest_lengths_m:
            a["rest_lengths_m"] = np.asarray(meta.rest_lengths_m, dtype=np.float64)
        if meta.gravity_m_s2:
            a["gravity_m_s2"] = np.asarray(meta.gravity_m_s2, dtype=np.float64)
        grp = h5.create_group("trajectories")
        for name, tr in trajectories.items():
            g = grp.create_group(name)
            for key in ("keypoints_m", "keypoints_true_m", "controls", "gripper_pose"):
                g.create_dataset(key, data=np.asarray(getattr(tr, key), dtype=np.float64), compression="gzip", compression_opts=4,
                                 fletcher32=True)
            if tr.keypoint_confidence is not None:
                g.create_dataset("keypoint_confidence", data=np.asarray(tr.keypoint_confidence, dtype=np.float32),
                                 compression="gzip", compression_opts=4, fletcher32=True)
            g.attrs["fiber"] = json.dumps(tr.fiber)
            if tr.rollout:
                g.attrs["rollout"] = tr.rollout
            if tr.file_id:
                g.attrs["file_id"] = tr.file_id
            if tr.driven_nodes is not None:
                g.attrs["driven_nodes"] = json.dumps([int(i) for i in tr.driven_nodes])
            if tr.rest_lengths_m is not None:
                g.attrs["rest_lengths_m"] = json.dumps([float(v) for v in tr.rest_lengths_m])
            if tr.resampled_from_hz is not None:
                g.attrs["resampled_from_hz"] = float(tr.resampled_from_hz)
        sp = h5.create_group("split")
        for part in ("train", "val", "test"):
            sp.create_dataset(part, data=np.array(split.get(part, []), dtype=h5py.string_dtype()))
    return path


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _attr(attrs, key: str, where: str):
    if key not in attrs:
        raise DataError(f"{where}: missing root attribute '{key}'")
    value = attrs[key]
    return value.decode() if isinstance(value, bytes) else value


def read_dataset(path: Path | str) -> FiberDataset:
    """Load and validate a dataset file; any defect (also a corrupt HDF5 block or attribute) is a one-line `DataError`."""
    try:
        return _read_dataset(path)
    except DataError:
        raise
    except (OSError, KeyError, ValueError, TypeError, IndexError, AttributeError, RuntimeError) as err:
        detail = str(err).splitlines()[0][:100] if str(err) else ""
        raise DataError(f"{path}: corrupt dataset file ({type(err).__name__}: {detail})") from None


def _read_dataset(path: Path | str) -> FiberDataset:
    import h5py

    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise DataError(f"{where}: dataset file not found")
    try:
        h5 = h5py.File(path, "r")
    except OSError:
        raise DataError(f"{where}: not an HDF5 file (corrupt or another format)") from None
    with h5:
        a = h5.attrs
        if a.get("format") != FORMAT:
            raise DataError(f"{where}: not a {FORMAT} file (attribute 'format' = {a.get('format')!r})")
        version = int(_attr(a, "format_version", where))
        if version != FORMAT_VERSION:
            raise DataError(f"{where}: format_version {version} not supported (this coiler reads {FORMAT_VERSION})")
        try:
            meta = DatasetMeta(
                N=int(_attr(a, "N", where)), d=int(_attr(a, "d", where)), n_u=int(_attr(a, "n_u", where)),
                dt_s=float(_attr(a, "dt_s", where)),
                fixed_nodes=tuple(int(i) for i in np.atleast_1d(_attr(a, "fixed_nodes", where))),
                control_layout=tuple(json.loads(_attr(a, "control_layout", where))),
                control_names=tuple(json.loads(_attr(a, "control_names", where))),
                control_frame=str(a.get("control_frame", "table")),
                fiber=json.loads(a.get("fiber", "{}")), seed=int(a.get("seed", 0)), command=str(a.get("command", "")),
                source=str(a.get("source", "")), perception=str(a.get("perception", "")),
                rest_lengths_m=tuple(float(v) for v in np.atleast_1d(a["rest_lengths_m"])) if "rest_lengths_m" in a else (),
                gravity_m_s2=tuple(float(v) for v in np.atleast_1d(a["gravity_m_s2"])) if "gravity_m_s2" in a else (),
            )
        except (ValueError, TypeError) as err:
            raise DataError(f"{where}: malformed root attribute ({err})") from None
        _check_meta(meta, where)
        if "trajectories" not in h5 or len(h5["trajectories"]) == 0:
            raise DataError(f"{where}: missing group 'trajectories' (or it is empty)")
        trajs: dict[str, Trajectory] = {}
        for name, g in h5["trajectories"].items():
            arrays = {}
            for key in ("keypoints_m", "keypoints_true_m", "controls", "gripper_pose"):
                if key not in g:
                    raise DataError(f"{where}: trajectory '{name}': missing dataset '{key}'")
                arrays[key] = np.asarray(g[key][()], dtype=np.float64)
            conf = np.asarray(g["keypoint_confidence"][()], dtype=np.float64) if "keypoint_confidence" in g else None
            rollout = g.attrs.get("rollout", "")
            file_id = g.attrs.get("file_id", "")
            driven = g.attrs.get("driven_nodes")
            rest = g.attrs.get("rest_lengths_m")
            resampled = g.attrs.get("resampled_from_hz")
            tr = Trajectory(**arrays, fiber=json.loads(g.attrs.get("fiber", "{}")), keypoint_confidence=conf,
                            rollout=rollout.decode() if isinstance(rollout, bytes) else str(rollout),
                            file_id=file_id.decode() if isinstance(file_id, bytes) else str(file_id),
                            driven_nodes=None if driven is None else tuple(int(i) for i in json.loads(driven)),
                            rest_lengths_m=None if rest is None else tuple(float(v) for v in json.loads(rest)),
                            resampled_from_hz=None if resampled is None else float(resampled))
            _check_traj(meta, name, tr, where)
            trajs[name] = tr
        split: dict[str, list[str]] = {}
        if "split" in h5:
            for part in ("train", "val", "test"):
                if part in h5["split"]:
                    split[part] = [s.decode() if isinstance(s, bytes) else str(s) for s in h5["split"][part][()]]
                    unknown = [s for s in split[part] if s not in trajs]
                    if unknown:
                        raise DataError(f"{where}: split '{part}' names unknown trajectory '{unknown[0]}'")
        if not split:
            split = split_names(list(trajs), meta.seed, groups={n: t.rollout for n, t in trajs.items()})
    return FiberDataset(meta=meta, trajectories=trajs, split=split, path=path, sha256=_file_sha256(path))


# --------------------------------------------------------------------------------------------- converter
def from_arrays(keypoints_m, controls, dt_s: float, fixed_nodes, control_layout, control_names=None,
                keypoints_true_m=None, gripper_pose=None, fiber: dict | None = None, seed: int = 0,
                command: str = "", source: str = "numpy", perception: str = "unknown") -> tuple[DatasetMeta, dict[str, Trajectory]]:
    """Convert plain numpy arrays of your own recordings into a dataset (write it with `write_dataset`).

    keypoints_m: a list of (T_i, N, d) arrays or one (B, T, N, d) array, metres, ordered along the cable;
    controls: matching (T_i, n_u) arrays (the input applied from sample t to t+1); dt_s: sample period;
    fixed_nodes: keypoints that never move; control_layout: [{"node": k, "inputs": [..], "kind": ".."}] per
    driven keypoint (e.g. two arms: two entries); keypoints_true_m: ground truth if known (else the
    perceived keypoints are used); gripper_pose: (T_i, G, 7) if known (else the driven keypoints' positions
    with an identity orientation). Example (3D, both ends held by two arms with 6-D twists each)::

        meta, trajs = from_arrays(kp, u, 0.1, fixed_nodes=[],
            control_layout=[{"node": 0, "inputs": list(range(6)), "kind": "twist"},
                            {"node": 19, "inputs": list(range(6, 12)), "kind": "twist"}])
        write_dataset("mycable.h5", meta, trajs)
    """
    kp_list = [np.asarray(k, dtype=np.float64) for k in (keypoints_m if isinstance(keypoints_m, (list, tuple)) else list(np.asarray(keypoints_m)))]
    u_list = [np.asarray(u, dtype=np.float64) for u in (controls if isinstance(controls, (list, tuple)) else list(np.asarray(controls)))]
    if len(kp_list) != len(u_list):
        raise DataError(f"from_arrays: {len(kp_list)} keypoint trajectories but {len(u_list)} control trajectories")
    if not kp_list or kp_list[0].ndim != 3:
        raise DataError("from_arrays: keypoints_m must be (T, N, d) per trajectory")
    _, N, d = kp_list[0].shape
    n_u = u_list[0].shape[-1] if u_list[0].ndim == 2 else -1
    layout = tuple(dict(g) for g in control_layout)
    names = tuple(control_names) if control_names is not None else tuple(f"u{i}" for i in range(max(n_u, 0)))
    meta = DatasetMeta(N=N, d=d, n_u=n_u, dt_s=float(dt_s), fixed_nodes=tuple(int(i) for i in fixed_nodes), control_layout=layout,
                       control_names=names, fiber=dict(fiber or {}), seed=int(seed), command=command, source=source, perception=perception)
    _check_meta(meta, "from_arrays")
    true_list = keypoints_true_m if keypoints_true_m is not None else [None] * len(kp_list)
    pose_list = gripper_pose if gripper_pose is not None else [None] * len(kp_list)
    trajs: dict[str, Trajectory] = {}
    for i, (kp, u) in enumerate(zip(kp_list, u_list)):
        truth = kp.copy() if true_list[i] is None else np.asarray(true_list[i], dtype=np.float64)
        if pose_list[i] is None:
            pose = np.zeros((kp.shape[0], len(layout), 7))
            for gi, g in enumerate(layout):
                pose[:, gi, :d] = kp[:, int(g["node"])]
                pose[:, gi, 6] = 1.0
        else:
            pose = np.asarray(pose_list[i], dtype=np.float64)
        tr = Trajectory(keypoints_m=kp, keypoints_true_m=truth, controls=u, gripper_pose=pose, fiber=dict(fiber or {}))
        name = f"traj_{i:05d}"
        _check_traj(meta, name, tr, "from_arrays")
        trajs[name] = tr
    return meta, trajs


# --------------------------------------------------------------------------------------------- samples
@dataclass
class Windows:
    """Training/evaluation windows cut from trajectories.

    history: (S, m+1, N, d) perceived keypoints X(t-m..t); controls: (S, H, n_u) u(t..t+H-1);
    future: (S, H, N, d) perceived X(t+1..t+H); future_true: the same from ground truth;
    future_confidence: (S, H, N) the sensor's confidence in ``future`` (0 = a hidden marker's fill-in);
    gripper_pose: (S, m+1+H, G, 7) the driven nodes' tool poses at t-m..t+H (the clamps' orientations).
    """

    history: np.ndarray
    controls: np.ndarray
    future: np.ndarray
    future_true: np.ndarray
    future_confidence: np.ndarray | None = None
    gripper_pose: np.ndarray | None = None

    def __len__(self) -> int:
        return self.history.shape[0]


def windows(ds: FiberDataset, names: list[str], m: int, horizon: int = 1, stride: int = 1) -> Windows:
    """All windows with m+1 history states and ``horizon`` future states from the named trajectories."""
    hs, us, fs, ts, cs, gs = [], [], [], [], [], []
    for name in names:
        tr = ds.trajectories[name]
        T = tr.keypoints_m.shape[0]
        conf = tr.confidence()
        for t in range(m, T - horizon, stride):
            hs.append(tr.keypoints_m[t - m:t + 1])
            us.append(tr.controls[t:t + horizon])
            fs.append(tr.keypoints_m[t + 1:t + 1 + horizon])
            ts.append(tr.keypoints_true_m[t + 1:t + 1 + horizon])
            cs.append(conf[t + 1:t + 1 + horizon])
            gs.append(tr.gripper_pose[t - m:t + 1 + horizon])
    N, d, n_u = ds.meta.N, ds.meta.d, ds.meta.n_u
    if not hs:
        G = len(ds.meta.control_layout)
        return Windows(np.zeros((0, m + 1, N, d)), np.zeros((0, horizon, n_u)), np.zeros((0, horizon, N, d)),
                       np.zeros((0, horizon, N, d)), np.zeros((0, horizon, N)), np.zeros((0, m + 1 + horizon, G, 7)))
    return Windows(np.stack(hs), np.stack(us), np.stack(fs), np.stack(ts), np.stack(cs), np.stack(gs))

"""A folder of finished trial records, keyed by everything that fixes a trial's result, so a batch can resume.

Layout of a batch folder (``coiler trials --out DIR``)::

    DIR/batch.json            the grid of the last `coiler trials` on DIR: tasks, controllers, seeds, each trial's key
    DIR/records/<key>.json    one finished trial: its key fields and its summary (written atomically)
    DIR/runs/                 the trials' run folders
    DIR/table.json, table.md, table.png   the table of whatever is finished (`coiler report DIR` rebuilds them)

A trial's key is the SHA-256 of its task's content (the validated task and its fiber, so comments and formatting do not
count), the controller, the SHA-256 of the controller's model file, the seed, the simulated duration, the coiler version,
the SHA-256 of the shipped configs a trial reads (rig, robot, camera, perception, loop, controllers) and the trial protocol
when it is not the hold rule (`coiler.stopping`), so a batch resumed under another protocol never mixes the two. A changed input gives
new keys for exactly the trials it affects; their old records stay (a revert finds them again). Records are written to a
temp file and renamed into place, so a killed process leaves at most a ``.tmp`` file, which is never read; a record that
does not parse or whose content does not match its key is ignored (and the trial redone).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import coiler
from coiler import controller_registry
from coiler.cache import atomic_write_text
from coiler.core.config import config_root
from coiler.core.errors import DataError
from coiler.online_adapt import split_label
from coiler.report import to_json
from coiler.tasks import Task

RECORD_FORMAT = "coiler.trial_record"
RECORD_VERSION = 1
# config folders that do not fix a trial (tasks and fibers enter through the task's own content; predictor = training;
# suites name tasks, seeds and the protocol, which enter the key themselves)
_CONFIG_SKIP = ("tasks", "fibers", "predictor", "suites")

# Fields of a trial summary that depend on the machine and its load, not on the seed: everything else is a figure and is
# bit-identical however the trial ran (alone, in a pool, on Ray).
TIMING_KEYS = frozenset({"wall_time_s", "tick_compute_ms_p50", "tick_compute_ms_p99", "tick_decision_ms_p50",
                         "tick_decision_ms_p99", "tick_compute_ms_max", "tick_decision_ms_max", "stage_ms", "overruns",
                         "overrun_ticks", "run_dir",
                         "command", "tick_compute_ms_p99_max", "wall_over_sim", "wall_s"})


def figures(obj):
    """``obj`` (a summary, a table, a list of them) without its timing fields (`TIMING_KEYS`, the 'overrun' status count)."""
    if isinstance(obj, dict):
        return {k: figures(v) for k, v in obj.items() if k not in TIMING_KEYS and k != "overrun"}
    if isinstance(obj, list):
        return [figures(v) for v in obj]
    return obj


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sha256_json(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def task_sha256(task: Task) -> str:
    """Hash of the task's validated content and its fiber's (not of the file's bytes)."""
    return _sha256_json([task.config.model_dump(mode="json"), task.fiber.model_dump(mode="json")])


def configs_sha256(root: Path | None = None) -> str:
    """Hash of the config files a trial reads (everything under the config root but tasks/, fibers/, predictor/, suites/)."""
    root = Path(root or config_root())
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.yaml")):
        rel = path.relative_to(root)
        if rel.parts[0] in _CONFIG_SKIP:
            continue
        h.update(str(rel.as_posix()).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


@dataclass(frozen=True)
class TrialKey:
    """What fixes a trial's result; ``key`` is its hash (the record's file name)."""

    task: str
    task_sha256: str
    controller: str
    model_sha256: str | None
    seed: int
    duration_s: float | None
    coiler_version: str
    configs_sha256: str
    protocol: dict | None = None  # the trial protocol (`coiler.stopping`); None: the hold rule

    def fields(self) -> dict:
        """The key's fields; ``protocol`` only when not the hold rule, so records made before protocols keep their keys."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        if out["protocol"] is None:
            del out["protocol"]
        return out

    @property
    def key(self) -> str:
        return _sha256_json(self.fields())[:32]


class KeyMaker:
    """Builds `TrialKey`s, hashing each model file and the configs once; ``models_dir``: where models are chosen from
    (None: the shipped folder) — the key holds the chosen file's sha256."""

    def __init__(self, models_dir: Path | None = None) -> None:
        self._model: dict[Path, str] = {}
        self._configs = configs_sha256()
        self.models_dir = models_dir

    def __call__(self, task: Task, controller: str, seed: int, duration_s: float | None = None,
                 protocol: dict | None = None) -> TrialKey:
        path = controller_registry.model_file(split_label(controller)[0], task, models_dir=self.models_dir)
        digest = None
        if path is not None:
            if path not in self._model:
                if not path.is_file():
                    raise DataError(f"{path}: model file for controller '{controller}' not found")
                self._model[path] = sha256_file(path)
            digest = self._model[path]
        return TrialKey(task.name, task_sha256(task), controller, digest, int(seed),
                        None if duration_s is None else float(duration_s), coiler.__version__, self._configs,
                        None if protocol is None or protocol.get("rule") == "hold" else dict(protocol))


class ResultStore:
    """The records folder of a batch folder."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.records = self.root / "records"

    def path(self, key: str) -> Path:
        return self.records / f"{key}.json"

    def write(self, key: TrialKey, summary: dict) -> Path:
        doc = {"format": RECORD_FORMAT, "version": RECORD_VERSION, "key": key.key, "key_fields": key.fields(), "summary": summary}

        return atomic_write_text(self.path(key.key), to_json(doc) + "\n")

    def read(self, key: str) -> dict | None:
        """The summary of the finished trial ``key``, or None when there is no valid record (missing, torn, foreign)."""
        path = self.path(key)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT or doc.get("key") != key:
            return None
        fields = doc.get("key_fields")
        if not isinstance(fields, dict) or _sha256_json(fields)[:32] != key or not isinstance(doc.get("summary"), dict):
            return None
        return doc["summary"]

    def keys(self) -> list[str]:
        """Keys of every valid record in the folder (temp files are never records)."""
        if not self.records.is_dir():
            return []
        return sorted(p.stem for p in self.records.glob("*.json") if not p.name.startswith(".") and self.read(p.stem) is not None)

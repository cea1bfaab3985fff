"""`RigLifecycle`: what every simulated cell does the same way around its physics — built from config names or paths
(`from_names`), closed (`close`: the physics client and the arms' kinematics clients), used as a context manager.

A cell class sets `_configs` (its rig, camera and robot configs: the model type(s) a value may already be, and the
loader of a name / path / None = the shipped file) and takes ``(fiber, rig, camera, robot)`` in its constructor; it
keeps its physics client in ``client`` and its arms in `_arm_handles()`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pybullet as p

from coiler.core.config import load_named
from coiler.core.schemas import FiberConfig

#: per config (rig, camera, robot): the model type(s) a given value may be, and the loader of a name / path / None
ConfigSpec = tuple[type | tuple[type, ...], Callable[[Any], Any]]


class RigLifecycle:
    """Mixin: `from_names`, `close`, the context manager."""

    client: int | None

    @classmethod
    def _configs(cls) -> tuple[ConfigSpec, ConfigSpec, ConfigSpec]:
        raise NotImplementedError

    @classmethod
    def from_names(cls, fiber: str | FiberConfig = "fiber_0p6", rig_config: str | Path | Any | None = None,
                   camera_config: str | Path | Any | None = None, robot_config: str | Path | Any | None = None):
        """A cell from config names/paths or config objects (None = the cell's shipped rig, camera and robot files).

        ``fiber``: a name under configs/fibers/ or a YAML path, or a `FiberConfig`. Unknown names and bad files raise a
        one-line `CoilerError`.
        """
        fib = fiber if isinstance(fiber, FiberConfig) else load_named(FiberConfig, "fibers", fiber)
        given = (rig_config, camera_config, robot_config)
        return cls(fib, *(value if isinstance(value, kinds) else load(value) for value, (kinds, load) in zip(given, cls._configs())))

    def _arm_handles(self) -> list:
        """The arms whose kinematics clients `close` closes (and forgets)."""
        raise NotImplementedError

    def _forget_arms(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Disconnect the physics client and the arms' kinematics clients (idempotent)."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None
        for arm in self._arm_handles():
            arm.close()
        self._forget_arms()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

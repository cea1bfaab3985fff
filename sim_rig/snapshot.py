"""Save and restore a simulated cell's whole state (evaluation only: perturb a trial's state, then go back).

A cell's state is the physics world (PyBullet's in-memory ``saveState``: every body's pose and velocity, the contact
cache) plus what the Python side keeps between physics steps: the rig clock (requested time, physics steps, counters),
each arm's servo stream and kinematic joint state, and the driven clamp bodies' poses and targets. Used by
`coiler.bench.jacobian` for the finite-difference Jacobian of the rig; works for the planar `SimRig` and the
two-arm `DualArmRig`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import pybullet as p

_CLOCK = ("_requested_s", "_steps", "stats", "_warned")
_SERVO = ("cmd_q", "cmd_from_q", "cmd_qd", "cmd_t")
_ARM = ("q", "qd")
_CLAMP = ("pose_p", "pose_q", "target_p", "target_q")


@dataclass
class RigSnapshot:
    """A saved cell state: the PyBullet state id and the Python side's values per object."""

    state_id: int
    values: list[tuple[object, dict]]


def _parts(rig) -> list[tuple[object, tuple[str, ...]]]:
    servos = list(getattr(rig, "servos", None) or [rig.servo])
    arms = list(getattr(rig, "arms", None) or [rig.arm])
    clamps = [c for c in (getattr(rig.fiber, "_clamp", None), getattr(rig.fiber, "_start_clamp", None)) if c is not None]
    return [(rig, _CLOCK), *((s, _SERVO) for s in servos), *((a, _ARM) for a in arms), *((c, _CLAMP) for c in clamps)]


def save(rig) -> RigSnapshot:
    """The cell's state now (after `reset`); free it with `discard` when done."""
    rig._require_reset()
    values = [(obj, {k: copy.deepcopy(getattr(obj, k)) for k in names}) for obj, names in _parts(rig)]
    return RigSnapshot(p.saveState(physicsClientId=rig.client), values)


def restore(rig, snap: RigSnapshot) -> None:
    """Put the cell back into the saved state (the same world: no `reset` in between)."""
    p.restoreState(stateId=snap.state_id, physicsClientId=rig.client)
    for obj, vals in snap.values:
        for k, v in vals.items():
            setattr(obj, k, copy.deepcopy(v))


def discard(rig, snap: RigSnapshot) -> None:
    """Free the saved PyBullet state."""
    p.removeState(snap.state_id, physicsClientId=rig.client)

"""The control layout: how many arms a cell drives and which twist components each arm's part of the control u uses.

The MPC, the shape controller and the motion generator are written once for every cell; what a cell drives is this
layout. u stacks the arms' parts in arm order; each part lists its linear components first (vx, vy[, vz]: the arm's
TCP-point velocity, m/s, table frame), then its angular ones (rad/s). The planar cell: one arm (vx, vy, ωz); the
two-arm cell: two arms with the full twist (vx, vy, vz, ωx, ωy, ωz) each.

The fiber has two ends, ordered as its keypoints: an arm holds each of the last ``n_arms`` ends and the others are
clipped to the table (one arm: the first keypoint is the clip, the last the gripper; two arms: arm 0 holds the first
keypoint, arm 1 the last).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from coiler.core.errors import ConfigError

LINEAR = ("vx_m_s", "vy_m_s", "vz_m_s")
ANGULAR = ("wx_rad_s", "wy_rad_s", "wz_rad_s")
FIBER_ENDS = 2
PLANE = 2  # every arm moves at least in the table's plane (vx, vy)


@dataclass(frozen=True)
class ArmControls:
    """One arm's part of u: its component names (`LINEAR` prefix, then any of `ANGULAR` in that order) and where it
    starts in u."""

    components: tuple[str, ...]
    offset: int

    @property
    def d(self) -> int:
        """Spatial dimension the arm moves in (its linear components)."""
        return sum(c in LINEAR for c in self.components)

    @property
    def linear(self) -> slice:
        """The arm's linear components in u."""
        return slice(self.offset, self.offset + self.d)

    @property
    def angular(self) -> slice:
        """The arm's angular components in u."""
        return slice(self.offset + self.d, self.offset + len(self.components))

    @property
    def rotation(self) -> tuple[str, ...]:
        """The arm's angular component names."""
        return self.components[self.d :]

    @property
    def yaw_only(self) -> bool:
        """The tool turns about the vertical alone (ωz): its axis stays vertical, so its yaw is its whole orientation."""
        return self.rotation == ("wz_rad_s",)

    @property
    def tilts(self) -> bool:
        """The tool axis can tilt (the full angular velocity ωx, ωy, ωz is commanded)."""
        return self.rotation == ANGULAR


@dataclass(frozen=True)
class ControlLayout:
    """The arms' parts of the control u, in arm order (`ArmControls`); validated at construction."""

    arms: tuple[ArmControls, ...]

    @classmethod
    def of(cls, arms: Sequence[Sequence[str]]) -> ControlLayout:
        """A layout from each arm's component names; a malformed one is a `ConfigError` naming what is wrong."""
        if not 1 <= len(arms) <= FIBER_ENDS:
            raise ConfigError(f"control layout: expected 1 or {FIBER_ENDS} arms (a fiber has {FIBER_ENDS} ends), got {len(arms)}")
        parts, offset = [], 0
        for i, comps in enumerate(arms):
            comps = tuple(comps)
            d = sum(c in LINEAR for c in comps)
            rot = comps[d:]
            if comps[:d] != LINEAR[:d] or d < PLANE or any(c not in ANGULAR for c in rot) or list(rot) != sorted(rot, key=ANGULAR.index) \
                    or len(set(rot)) != len(rot):
                raise ConfigError(f"control layout: arm {i}: expected {', '.join(LINEAR[:2])}[, {LINEAR[2]}] then angular components "
                                  f"in the order {', '.join(ANGULAR)}, got {list(comps)}")
            parts.append(ArmControls(comps, offset))
            offset += len(comps)
        if len({p.d for p in parts}) != 1:
            raise ConfigError(f"control layout: every arm must move in the same dimension, got {[p.d for p in parts]}")
        return cls(tuple(parts))

    @classmethod
    def uniform(cls, components: Sequence[str], n_arms: int) -> ControlLayout:
        """``n_arms`` arms, each with the same components (e.g. `coiler.core.types.twist_layout` of the task's dimension)."""
        return cls.of([tuple(components)] * n_arms)

    @classmethod
    def one_arm(cls, dim: int, n_u: int) -> ControlLayout:
        """One arm moving in ``dim`` axes whose n_u components are the linear ones, then the last n_u − dim angular ones
        (dim = 2, n_u = 3: vx, vy, ωz; dim = 3, n_u = 6: the full twist)."""
        n_rot = n_u - dim
        if not PLANE <= dim <= len(LINEAR) or not 0 <= n_rot <= len(ANGULAR):
            raise ConfigError(f"control layout: need dim in [2, 3] and 0 <= n_u - dim <= 3; got dim={dim}, n_u={n_u}")
        return cls.of([LINEAR[:dim] + ANGULAR[len(ANGULAR) - n_rot :]])

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def n_u(self) -> int:
        """Length of u."""
        return sum(len(a.components) for a in self.arms)

    @property
    def d(self) -> int:
        """Spatial dimension of the arms' motion (and of the keypoints)."""
        return self.arms[0].d

    @property
    def n_clipped(self) -> int:
        """Fiber ends clipped to the table (the first ones in keypoint order): the ends no arm holds."""
        return FIBER_ENDS - self.n_arms

    @property
    def names(self) -> tuple[str, ...]:
        """u's component names, ``arm<a>_<component>`` for several arms, the bare component names for one."""
        if self.n_arms == 1:
            return self.arms[0].components
        return tuple(f"arm{i}_{c}" for i, a in enumerate(self.arms) for c in a.components)

    def per_arm(self, u) -> list:
        """u split into the arms' parts."""
        return [u[a.offset : a.offset + len(a.components)] for a in self.arms]

"""The loop's safety rules: small objects the loop asks in turn every tick; the first to trip names the stop.

Each rule sees one `TickContext` (what the tick perceived, decided and did; kinematics and perception only, never ground
truth) and returns a `Verdict` — an event to log, and for a trip the kind of stop and its reason — or None. Rules are
asked in a phase: ``plan`` rules before the tick's command is sent (a trip zeroes the tick's twist), ``act`` rules after
the tick's servo commands were streamed, ``pace`` rules after the clock's deadline. Every threshold is a field of
`SafetyConfig` (configs/loop.yaml); the policy:

| rule | trips when | stop |
|---|---|---|
| `TcpHeightRule` | planar tasks: the TCP (kinematics) more than ``height_stop_m`` above its start height, or below its start by as much or below the table top + ``table_clearance_m``, whichever comes first (one-sided: it never lets the TCP under the table) | protective |
| `TableClearanceRule` | the two-arm cell: a TCP (kinematics) below the table top + ``table_clearance_m`` | protective |
| `OverstretchRule` | gripper-to-clip distance (two-arm cell: gripper-to-gripper, 3D) above ``overstretch_stop_fraction`` of the fiber length | protective |
| `GripperSlipRule` | the seen marker next to a held one farther from its TCP than the marker spacing + ``slip_margin_m`` (an inextensible fiber's chord never exceeds its arc) for ``slip_ticks`` consecutive ticks (two-arm cell: either gripper, 3D) | protective |
| `SensorLostRule` | the sensor lost for ``lost_ticks_abort`` consecutive ticks | fault |
| `IntermittentSensorRule` | the sensor lost in more than ``lost_window_fraction`` of the last ``lost_window_ticks`` ticks | fault |
| `ModelFaultRule` | the controller reported a model fault (NaN, exception) or gave an invalid twist for ``model_fault_ticks`` consecutive ticks | fault |
| `CommandRefusedRule` | the rig refused a joint command (outside its limits) | protective |
| `MotionErrorRule` | the motion generator reported an error on any servo cycle of the tick | protective |
| `OverrunRule` | wall-clock pacing only (``--realtime``): ``overrun_stop_ticks`` consecutive ticks over their deadline | protective |

The planar cell asks `default_rules`, the two-arm cell `dual_rules` — the same rule classes; the two-arm cell has no
height band (its tools move in 3D) but keeps the table floor.

A stop of either kind ends the trial: the tick's twist is zero (plan-phase trips), and the loop then streams zero twist
through the jerk-limited motion generator until the arm is at rest (``brake_timeout_s`` at most). A protective stop is
the cell protecting itself or the fiber from a hazard; a fault stop is the loop losing what it needs to control.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from pydantic import Field

from coiler.core.config import StrictModel
from coiler.core.types import ControlTarget, Keypoints, SensorStatus

MODEL_FAULT_PREFIXES = ("model_", "controller_error")  # controller statuses that mean the model (or controller) failed


class SafetyConfig(StrictModel):
    """Safety thresholds of the loop (see the policy table in `coiler.safety`)."""

    lost_ticks_abort: int = Field(default=10, ge=1, description="consecutive 'lost' sensor ticks that end a trial as a fault")
    lost_window_ticks: int = Field(default=20, ge=1, le=10000, description="window (ticks) of the intermittent sensor-loss rule")
    lost_window_fraction: float = Field(default=0.5, gt=0.0, lt=1.0, description="fault stop when the sensor was lost in more than this fraction of the window")
    model_fault_ticks: int = Field(default=5, ge=1, description="consecutive ticks of model NaN / exception / invalid twist that end a trial as a fault")
    overrun_stop_ticks: int = Field(default=5, ge=1, description="wall-clock pacing: consecutive overrun ticks that trigger a protective stop")
    overstretch_stop_fraction: float = Field(default=0.98, gt=0.0, le=1.0, description="gripper-clip distance / fiber length that triggers a protective stop")
    height_stop_m: float = Field(default=0.005, gt=0.0, le=0.1, description="planar tasks: TCP height deviation from its start (kinematics) that triggers a protective stop")
    table_clearance_m: float = Field(default=0.0, ge=-0.01, le=0.05, description="planar tasks: the TCP below the table top + this (table frame z = 0 is the table top) triggers a protective stop; a negative value tolerates that depth under the table (only to reproduce results recorded before this rule, never on a real cell)")
    slip_margin_m: float = Field(default=0.01, gt=0.0, le=0.2, description="gripper slip: excess of the seen neighbour marker's distance to the TCP over the marker spacing (m)")
    slip_ticks: int = Field(default=3, ge=1, description="consecutive ticks over the slip margin that trigger a protective stop")
    brake_timeout_s: float = Field(default=2.0, gt=0.0, le=30.0, description="after a stop, zero twist is streamed until the arm is at rest, at most this long (rig time)")
    rest_speed_rad_s: float = Field(default=1e-3, gt=0.0, le=0.1, description="joint speed below which the arm counts as at rest after a stop")


class StopKind(str, enum.Enum):
    PROTECTIVE = "protective"
    FAULT = "fault"


class Phase(str, enum.Enum):
    PLAN = "plan"  # before the tick's command is sent
    ACT = "act"  # after the tick's servo commands
    PACE = "pace"  # after the clock's deadline


@dataclass(frozen=True)
class Verdict:
    """A rule's answer: ``event`` is logged in the tick; ``stop`` (with ``reason``) ends the trial, None only logs."""

    event: str
    stop: StopKind | None = None
    reason: str = ""


@dataclass
class TickContext:
    """What one tick perceived, decided and did, as the rules see it (SI units; kinematics and perception only).

    gripper_position_m: (3,) the (first) arm's TCP; gripper_positions_m: (n_arms, 3) every arm's TCP, arm 0 first (the
    one-arm cell: None, meaning ``gripper_position_m`` alone). Filled as the tick goes: the act fields after streaming,
    ``missed_deadlines`` after the clock.
    """

    k: int
    gripper_position_m: np.ndarray
    keypoints: Keypoints
    positions_m: np.ndarray
    sensor_lost: bool
    controller_status: str = "ok"
    controller_output_bad: bool = False
    refused_commands: int = 0
    motion_errors: int = 0
    missed_deadlines: int = 0
    gripper_positions_m: np.ndarray | None = None

    @property
    def tcps_m(self) -> np.ndarray:
        """(n_arms, 3) every arm's TCP position (kinematics), arm 0 first."""
        if self.gripper_positions_m is not None:
            return np.asarray(self.gripper_positions_m, float).reshape(-1, 3)
        return np.asarray(self.gripper_position_m, float).reshape(1, 3)


@runtime_checkable
class SafetyRule(Protocol):
    """One safety rule: ``reset()`` at the start of a trial, ``check(ctx)`` once a tick in its ``phase``."""

    name: str
    phase: Phase

    def reset(self) -> None: ...
    def check(self, ctx: TickContext) -> Verdict | None: ...


class TcpHeightRule:
    """Planar tasks: the TCP height (kinematics) stays in a band around its start height and never under the table top."""

    name, phase = "tcp_height", Phase.PLAN

    def __init__(self, band_m: float, table_clearance_m: float) -> None:
        self.band_m, self.clearance_m = band_m, table_clearance_m
        self._z_ref: float | None = None

    def reset(self) -> None:
        self._z_ref = None

    def check(self, ctx: TickContext) -> Verdict | None:
        z = float(ctx.gripper_position_m[2])
        if self._z_ref is None:
            self._z_ref = z
        if z - self._z_ref > self.band_m:
            return Verdict("height_stop", StopKind.PROTECTIVE, f"TCP height left its start by {(z - self._z_ref) * 1e3:.1f} mm (up)")
        floor = max(self._z_ref - self.band_m, self.clearance_m)
        if z < floor:
            where = (f"{-z * 1e3:.2f} mm below the table top" if z < 0.0 else f"{z * 1e3:.2f} mm above the table top")
            return Verdict("height_stop", StopKind.PROTECTIVE,
                           f"TCP height left its start by {(self._z_ref - z) * 1e3:.1f} mm (down, {where})")
        return None


class TableClearanceRule:
    """The two-arm cell: no TCP (kinematics) below the table top + ``table_clearance_m`` (the tools move in 3D, so there
    is no height band as in the planar cell, but the table stays a floor)."""

    name, phase = "table_clearance", Phase.PLAN

    def __init__(self, table_clearance_m: float) -> None:
        self.clearance_m = table_clearance_m

    def reset(self) -> None:
        pass

    def check(self, ctx: TickContext) -> Verdict | None:
        z = ctx.tcps_m[:, 2]
        i = int(np.argmin(z))
        if z[i] < self.clearance_m:
            where = f"{-z[i] * 1e3:.2f} mm below" if z[i] < 0.0 else f"{z[i] * 1e3:.2f} mm above"
            return Verdict("height_stop", StopKind.PROTECTIVE,
                           f"TCP of arm {i} {where} the table top (limit {self.clearance_m * 1e3:.1f} mm above it)")
        return None


class OverstretchRule:
    """The gripper (kinematics) never farther from the clip than a fraction of the fiber length; with ``clip_m`` None
    (the two-arm cell) the two grippers never farther apart than that (3D)."""

    name, phase = "overstretch", Phase.PLAN

    def __init__(self, clip_m: np.ndarray | None, fiber_length_m: float, fraction: float) -> None:
        self.clip_m = None if clip_m is None else np.asarray(clip_m, float)
        self.limit_m, self.fraction = fraction * fiber_length_m, fraction

    def reset(self) -> None:
        pass

    def check(self, ctx: TickContext) -> Verdict | None:
        if self.clip_m is None:
            tcps = ctx.tcps_m
            reach, what = float(np.linalg.norm(tcps[1] - tcps[0])), "grippers {:.3f} m apart"
        else:
            reach, what = float(np.linalg.norm(ctx.gripper_position_m[: self.clip_m.shape[0]] - self.clip_m)), "gripper {:.3f} m from the clip"
        if reach > self.limit_m:
            return Verdict("overstretch_stop", StopKind.PROTECTIVE,
                           f"overstretch: {what.format(reach)} (limit {self.fraction:.2f} L)")
        return None


class GripperSlipRule:
    """The fiber slipping out of a gripper: the seen marker next to a held one too far from its TCP, several ticks.

    held: the grippers as (neighbour marker index, arm index) — planar: the marker before the last, arm 0 (the default);
    the two-arm cell: marker 1 at arm 0 and marker N−2 at arm 1. Distances in the keypoints' dimension (2D / 3D); a tick
    counts when any gripper is over the margin.
    """

    name, phase = "gripper_slip", Phase.PLAN

    def __init__(self, spacing_m: float, margin_m: float, ticks: int, held: tuple[tuple[int, int], ...] = ((-2, 0),)) -> None:
        self.spacing_m, self.margin_m, self.ticks, self.held = spacing_m, margin_m, ticks, held
        self._runs = [0] * len(held)

    def reset(self) -> None:
        self._runs = [0] * len(self.held)

    def check(self, ctx: TickContext) -> Verdict | None:
        pos = ctx.positions_m
        if ctx.keypoints.status == SensorStatus.LOST or len(pos) < 2:
            return None
        d = pos.shape[1]
        tcps = ctx.tcps_m
        worst = None  # (run, gap, marker) of the gripper furthest into a slip
        for i, (m, arm) in enumerate(self.held):
            if not float(ctx.keypoints.confidence[m]) > 0.0:
                continue  # nothing seen to judge by: this gripper's run is kept (the marker may be hidden for a tick)
            gap = float(np.linalg.norm(pos[m, :d] - tcps[arm, :d])) - self.spacing_m
            self._runs[i] = self._runs[i] + 1 if gap > self.margin_m else 0
            if self._runs[i] and (worst is None or self._runs[i] > worst[0]):
                worst = (self._runs[i], gap, m % len(pos))
        if worst is None:
            return None
        run, gap, marker = worst
        if run >= self.ticks:
            return Verdict("gripper_slip", StopKind.PROTECTIVE,
                           f"fiber slipped in the gripper: marker {marker} is {gap * 1e3:.0f} mm farther from the TCP than the marker spacing")
        return Verdict("gripper_slip")


class _ConsecutiveTicks:
    """Counts consecutive ticks on which a condition held (the shared part of the run-length rules)."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self._run = 0

    def reset(self) -> None:
        self._run = 0

    def _count(self, condition: bool) -> bool:
        """Count this tick; True once the condition has held for ``ticks`` ticks in a row."""
        self._run = self._run + 1 if condition else 0
        return self._run >= self.ticks


class SensorLostRule(_ConsecutiveTicks):
    """The sensor lost for several consecutive ticks (the loop holds the arm still meanwhile)."""

    name, phase = "sensor_lost", Phase.PLAN

    def check(self, ctx: TickContext) -> Verdict | None:
        if self._count(bool(ctx.sensor_lost)):
            return Verdict("sensor_abort", StopKind.FAULT, f"sensor lost for {self._run} consecutive ticks")
        return None


class IntermittentSensorRule:
    """The sensor lost in too large a share of a sliding window, even if never for long at a time."""

    name, phase = "sensor_intermittent", Phase.PLAN

    def __init__(self, window_ticks: int, fraction: float) -> None:
        self.window_ticks, self.fraction = window_ticks, fraction
        self._lost: deque[bool] = deque(maxlen=window_ticks)

    def reset(self) -> None:
        self._lost.clear()

    def check(self, ctx: TickContext) -> Verdict | None:
        self._lost.append(bool(ctx.sensor_lost))
        n = sum(self._lost)
        if n > self.fraction * self.window_ticks:
            return Verdict("sensor_intermittent_stop", StopKind.FAULT,
                           f"sensor lost in {n} of the last {len(self._lost)} ticks (limit {self.fraction:.0%} of {self.window_ticks})")
        return None


class ModelFaultRule:
    """The controller's model failing (NaN, exception) or the controller giving no valid twist, several ticks in a row."""

    name, phase = "model_fault", Phase.PLAN

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self._run = 0
        self._last = ""

    def reset(self) -> None:
        self._run, self._last = 0, ""

    def check(self, ctx: TickContext) -> Verdict | None:
        model = ctx.controller_status.startswith(MODEL_FAULT_PREFIXES)
        bad = ctx.controller_output_bad or model
        self._run = self._run + 1 if bad else 0
        if bad:
            self._last = ctx.controller_status if model else f"invalid twist, status {ctx.controller_status}"
        if self._run >= self.ticks:
            return Verdict("model_fault_stop", StopKind.FAULT, f"model fault for {self._run} consecutive ticks ({self._last})")
        return None


class CommandRefusedRule:
    """A joint command the rig refused (outside its limits) is a protective stop."""

    name, phase = "command_refused", Phase.ACT

    def reset(self) -> None:
        pass

    def check(self, ctx: TickContext) -> Verdict | None:
        if ctx.refused_commands:
            return Verdict("command_refused", StopKind.PROTECTIVE, "a joint command outside the limits was refused by the rig")
        return None


class MotionErrorRule:
    """The motion generator reporting an error (bad twist, trajectory-generator failure) is a protective stop."""

    name, phase = "motion_error", Phase.ACT

    def reset(self) -> None:
        pass

    def check(self, ctx: TickContext) -> Verdict | None:
        if ctx.motion_errors:
            return Verdict("motion_error_stop", StopKind.PROTECTIVE,
                           f"the motion generator reported an error on {ctx.motion_errors} servo cycles")
        return None


class OverrunRule(_ConsecutiveTicks):
    """Wall-clock pacing: ticks that keep missing their deadline mean the cell is not controlled at its rate."""

    name, phase = "overrun", Phase.PACE

    def check(self, ctx: TickContext) -> Verdict | None:
        if self._count(bool(ctx.missed_deadlines)):
            return Verdict("overrun_stop", StopKind.PROTECTIVE, f"{self._run} consecutive ticks overran their deadline")
        return None


def default_rules(config: SafetyConfig, target: ControlTarget, realtime: bool) -> list[SafetyRule]:
    """The policy's rules for a task, in the order they are asked (the first to trip names the stop).

    realtime: wall-clock pacing; only then is an overrun a hazard (a headless lockstep trial counts overruns but a seed
    must fix its result, whatever the machine's load).
    """
    n = target.target_m.shape[0]
    rules: list[SafetyRule] = []
    if target.target_m.shape[1] == 2:
        rules.append(TcpHeightRule(config.height_stop_m, config.table_clearance_m))
    rules += [
        OverstretchRule(target.clip_m, target.fiber_length_m, config.overstretch_stop_fraction),
        GripperSlipRule(target.fiber_length_m / max(n - 1, 1), config.slip_margin_m, config.slip_ticks),
    ]
    return rules + _common_rules(config, realtime)


def dual_rules(config: SafetyConfig, n_markers: int, fiber_length_m: float, realtime: bool) -> list[SafetyRule]:
    """The policy's rules for the two-arm cell (both ends held): the table floor for both TCPs, gripper-to-gripper
    overstretch, slip at either gripper, then the rules every cell shares (sensor, model, commands, motion, pacing)."""
    return cell_rules(("table_clearance", "overstretch_between_grippers", "gripper_slip"), (0, -1), config, n_markers,
                      fiber_length_m, None, realtime)


def cell_rules(names: Sequence[str], held_markers: Sequence[int], config: SafetyConfig, n_markers: int, fiber_length_m: float,
               clip_m: np.ndarray | None, realtime: bool) -> list[SafetyRule]:
    """A cell's rules by name (its file's ``safety.rules``, `coiler.cells.CellConfig`), in order, then the rules every
    cell shares. held_markers: the marker each arm's gripper holds (arm 0 first; 0 the start, -1 the end): slip is
    judged at each one's inner neighbour; clip_m: the fixed end (``overstretch_from_clip``)."""
    spacing = fiber_length_m / max(n_markers - 1, 1)
    held = tuple((m + 1 if m >= 0 else m - 1, arm) for arm, m in enumerate(held_markers))
    make = {
        "tcp_height": lambda: TcpHeightRule(config.height_stop_m, config.table_clearance_m),
        "table_clearance": lambda: TableClearanceRule(config.table_clearance_m),
        "overstretch_from_clip": lambda: OverstretchRule(np.asarray(clip_m, float), fiber_length_m, config.overstretch_stop_fraction),
        "overstretch_between_grippers": lambda: OverstretchRule(None, fiber_length_m, config.overstretch_stop_fraction),
        "gripper_slip": lambda: GripperSlipRule(spacing, config.slip_margin_m, config.slip_ticks, held=held),
    }
    return [make[n]() for n in names] + _common_rules(config, realtime)


def _common_rules(config: SafetyConfig, realtime: bool) -> list[SafetyRule]:
    """The rules of every cell: sensor loss, model faults, refused commands, motion errors, (wall clock) overruns."""
    rules: list[SafetyRule] = [
        SensorLostRule(config.lost_ticks_abort),
        IntermittentSensorRule(config.lost_window_ticks, config.lost_window_fraction),
        ModelFaultRule(config.model_fault_ticks),
        CommandRefusedRule(),
        MotionErrorRule(),
    ]
    if realtime:
        rules.append(OverrunRule(config.overrun_stop_ticks))
    return rules

"""`WindingController`: winding onto a reel as a sequence of shapes that any shape controller (the MPC of every method)
tracks in turn, with the gripper kept out of the reel.

Winding is not one target shape: a fiber pulled straight at the final wound shape drags across the reel or pulls
through the gripper. The plan (`plan_stages`, from the task's reel, clip, fiber length and target only — no simulator
state): the taut wound shapes (`coiler.core.reel.wound_polyline`: lead to the reel, the wrapped arc, a straight tail to
the gripper) at wraps rising by ``stage_step_rad`` to the wrap whose shape is nearest the task's target, then the target
itself. Each stage is handed to the inner controller through its public `reset`; the next stage follows when
the perceived keypoints are within ``stage_tolerance_m`` of the stage (mean distance) or after ``stage_timeout_s``. The
first tick starts at the stage whose gripper end lies nearest the gripper (the fiber starts loose: a taut shape of less
wrap would send the gripper far out).

Guards on the inner controller's twist: the gripper keeps ``keepout_margin_m`` off the reel's surface (a velocity
toward the reel's axis is removed inside that ring); it stops pulling when the fiber is taut at the gripper (the seen
chord to the next marker longer than the spacing by ``taut_margin_m``: the force-limited grip would give way); speed and
yaw rate are capped. The inner controller's model (the predictor) is its own: the plan, not the model,
knows the reel.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pydantic import Field

from coiler.core.config import StrictModel
from coiler.core.interfaces import Controller
from coiler.core.reel import ReelConfig, at_arclengths, wound_polyline
from coiler.core.types import ControlDecision, ControlTarget, Observation


class WindingConfig(StrictModel):
    """configs/controllers/winding.yaml."""

    stage_step_rad: float = Field(default=math.radians(20.0), gt=0.0, le=math.pi, description="wrap added per stage (rad)")
    stage_tolerance_m: float = Field(default=0.015, gt=0.0, le=0.2, description="next stage once the mean keypoint "
                                     "distance to this one is below (m)")
    stage_timeout_s: float = Field(default=3.0, gt=0.0, le=60.0, description="... or after this long on it (s)")
    slack_m: float = Field(default=0.03, ge=0.0, le=0.2, description="planned shapes use this much less than the fiber's "
                           "length (m): a taut plan on the real fiber, whose wound arc stands off the reel, overstretches")
    keepout_margin_m: float = Field(default=0.02, ge=0.0, le=0.2, description="the gripper keeps this far off the reel's "
                                    "surface (m)")
    speed_max_m_s: float = Field(default=0.03, gt=0.0, le=1.0, description="gripper speed cap while winding (m/s)")
    rate_max_rad_s: float = Field(default=0.3, gt=0.0, le=5.0, description="gripper yaw-rate cap while winding (rad/s)")
    taut_margin_m: float = Field(default=0.003, ge=0.0, le=0.05, description="the gripper stops pulling once the seen "
                                 "chord from it to the next marker exceeds the marker spacing by this (m): the fiber is "
                                 "taut and the grip would give way (the loop's slip stop is at 10 mm)")


def plan_stages(reel: ReelConfig, target: ControlTarget, fiber_radius_m: float, arclengths_m: np.ndarray,
                cfg: WindingConfig) -> list[np.ndarray]:
    """The stage targets (each (N, 2)): taut wound shapes at rising wraps, then the task's target."""
    clip = np.asarray(target.clip_m, float)[:2]
    length = float(target.fiber_length_m) - cfg.slack_m
    s = np.minimum(np.asarray(arclengths_m, float), length)

    def shape(wrap: float) -> np.ndarray:
        return at_arclengths(wound_polyline(reel, clip, length, wrap, fiber_radius_m), s)

    goal = np.asarray(target.target_m, float)[:, :2]
    wraps = np.arange(0.0, 4.0 * math.pi + 1e-9, math.radians(2.0))
    errors = [float(np.linalg.norm(shape(w) - goal, axis=1).mean()) for w in wraps]
    best = float(wraps[int(np.argmin(errors))])
    stages = [shape(w) for w in np.arange(best - cfg.stage_step_rad, 0.0, -cfg.stage_step_rad)[::-1]]
    return stages + [goal]


class WindingController:
    """Wraps a shape controller (`coiler.core.interfaces.Controller`): stage targets in turn, the reel keep-out guard."""

    def __init__(self, inner: Controller, reel: ReelConfig, fiber_radius_m: float, arclengths_m: np.ndarray,
                 config: WindingConfig) -> None:
        self.inner, self.reel, self.config = inner, reel, config
        self.fiber_radius_m = fiber_radius_m
        self.arclengths_m = np.asarray(arclengths_m, float)
        self.stages: list[np.ndarray] = []
        self.stage = 0
        self._since_s: float | None = None
        self._target: ControlTarget | None = None

    @property
    def history_len(self) -> int:
        return self.inner.history_len

    def reset(self, target: ControlTarget) -> None:
        self._target = target
        self.stages = plan_stages(self.reel, target, self.fiber_radius_m, self.arclengths_m, self.config)
        self.stage = 0
        self._since_s = None
        self._hand_over()

    def _hand_over(self) -> None:
        t = self._target
        goal = self.stages[self.stage]
        self.inner.reset(replace(t, target_m=goal.reshape(t.target_m.shape) if goal.shape == t.target_m.shape else
                                 np.column_stack([goal, t.target_m[:, 2:]])))

    def _advance(self, obs: Observation) -> None:
        if self._since_s is None:  # the first tick: start at the stage whose gripper end is nearest the gripper
            self._since_s = obs.time_s
            grip = np.asarray(obs.gripper_position_m, float)[:2]
            self.stage = int(np.argmin([np.linalg.norm(st[-1] - grip) for st in self.stages]))
            self._hand_over()
        if self.stage >= len(self.stages) - 1:
            return
        seen = np.asarray(obs.history_m[-1], float)[:, :2]
        err = float(np.linalg.norm(seen - self.stages[self.stage], axis=1).mean())
        if err < self.config.stage_tolerance_m or obs.time_s - self._since_s >= self.config.stage_timeout_s:
            self.stage += 1
            self._since_s = obs.time_s
            self._hand_over()

    def step(self, obs: Observation) -> ControlDecision:
        self._advance(obs)
        decision = self.inner.step(obs)
        twist = self.guarded(np.asarray(decision.twist, float), obs)
        info = {**decision.info, "winding_stage": self.stage, "winding_stages": len(self.stages)}
        return ControlDecision(twist, decision.status, info)

    def guarded(self, twist: np.ndarray, obs: Observation) -> np.ndarray:
        """The guards together: not pulling a taut fiber, then the keep-out (last: the gripper never enters the reel);
        when removing the inward part makes it pull again, no linear velocity at all; then the caps."""
        grip = np.asarray(obs.gripper_position_m, float)
        out = self.keep_out(self.not_pulling(twist, obs), grip)
        if not np.allclose(self.not_pulling(out, obs), out):
            out = out.copy()
            out[:2] = 0.0
        return self.capped(out)

    def capped(self, twist: np.ndarray) -> np.ndarray:
        """``twist`` within the winding speed and yaw-rate caps (scaled, direction kept)."""
        out = twist.copy()
        v = float(np.linalg.norm(out[:2]))
        if v > self.config.speed_max_m_s:
            out[:2] *= self.config.speed_max_m_s / v
        if len(out) > 2:
            out[2:] = np.clip(out[2:], -self.config.rate_max_rad_s, self.config.rate_max_rad_s)
        return out

    def not_pulling(self, twist: np.ndarray, obs: Observation) -> np.ndarray:
        """``twist`` without its velocity away from the next marker when the fiber is taut at the gripper."""
        seen = np.asarray(obs.history_m[-1], float)[:, :2]
        chord = seen[-1] - seen[-2]
        spacing = float(self.arclengths_m[-1] - self.arclengths_m[-2])
        dist = float(np.linalg.norm(chord))
        if dist <= spacing + self.config.taut_margin_m:
            return twist
        n = chord / dist
        outward = float(twist[:2] @ n)
        if outward <= 0.0:
            return twist
        out = twist.copy()
        out[:2] = twist[:2] - outward * n
        return out

    def keep_out(self, twist: np.ndarray, gripper_m: np.ndarray) -> np.ndarray:
        """``twist`` without its velocity toward the reel's axis when the gripper is within the keep-out ring."""
        rel = gripper_m[:2] - self.reel.center
        dist = float(np.linalg.norm(rel))
        if dist >= self.reel.radius_m + self.config.keepout_margin_m or dist < 1e-9:
            return twist
        n = rel / dist
        inward = float(twist[:2] @ n)
        if inward >= 0.0:
            return twist
        out = twist.copy()
        out[:2] = twist[:2] - inward * n
        return out

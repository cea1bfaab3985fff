"""The winding controller (controllers/winding.py): its plan of stages from the reel's geometry, stage hand-over, and the
guards on the inner controller's twist (reel keep-out, not pulling a taut fiber, speed caps)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coiler.core.reel import ReelConfig, at_arclengths, wound_polyline
from coiler.core.types import ControlDecision, ControlTarget, Keypoints, Observation, SensorStatus
from controllers.winding import WindingConfig, WindingController, plan_stages

REEL = ReelConfig(center_m=(0.05, 0.40), radius_m=0.08)
L, N, R_F = 1.0, 13, 0.0005
S = np.linspace(0.0, L, N)


class Recorder:
    """An inner controller that records the targets it is given and returns a fixed twist."""

    history_len = 1

    def __init__(self, twist):
        self.twist, self.targets = np.asarray(twist, float), []

    def reset(self, target: ControlTarget) -> None:
        self.targets.append(target.target_m.copy())

    def step(self, obs: Observation) -> ControlDecision:
        return ControlDecision(self.twist.copy(), "ok", {})


def _target(wrap: float, slack: float = 0.03) -> ControlTarget:
    goal = at_arclengths(wound_polyline(REEL, np.zeros(2), L - slack, wrap, R_F), np.minimum(S, L - slack))
    return ControlTarget(goal, np.ones(N), np.zeros(2), L, np.array([-0.6, -0.05]), np.array([0.8, 0.8]))


def _obs(keypoints, gripper, t=0.0) -> Observation:
    kp = np.asarray(keypoints, float)
    return Observation(Keypoints(kp, np.ones(N), SensorStatus.OK, t), kp[None], np.array([*gripper, 0.0]), 0.0,
                       np.zeros(3), t)


def test_the_plan_rises_in_wrap_to_the_target():
    cfg = WindingConfig()
    target = _target(math.radians(200.0))
    stages = plan_stages(REEL, target, R_F, S, cfg)
    np.testing.assert_array_equal(stages[-1], target.target_m)
    ends = [np.arctan2(st[-1, 1] - REEL.center[1], st[-1, 0] - REEL.center[0]) for st in stages[:-1]]
    assert len(stages) == 10  # 20, 40, ..., 180 deg, then the target (its wrap 200 deg is found within 2 deg)
    assert np.all(np.diff(np.unwrap(ends)) > 0)  # the gripper end goes round counter-clockwise


def test_stages_follow_when_reached_or_timed_out_and_start_nearest_the_gripper():
    cfg = WindingConfig(stage_timeout_s=1.0)
    inner = Recorder([0.0, 0.0, 0.0])
    ctrl = WindingController(inner, REEL, R_F, S, cfg)
    ctrl.reset(_target(math.radians(200.0)))
    stages = ctrl.stages
    ctrl.step(_obs(stages[3], stages[3][-1]))  # the gripper where stage 3 ends: start there (and it is reached)
    assert ctrl.stage == 4 and np.array_equal(inner.targets[-1], stages[4])
    far = stages[4] + 0.1
    ctrl.step(_obs(far, stages[4][-1], t=0.5))
    assert ctrl.stage == 4
    ctrl.step(_obs(far, stages[4][-1], t=1.0))  # timed out
    assert ctrl.stage == 5


def test_guards():
    cfg = WindingConfig(speed_max_m_s=0.03, rate_max_rad_s=0.3, keepout_margin_m=0.02, taut_margin_m=0.003)
    ctrl = WindingController(Recorder([0.0, 0.0, 0.0]), REEL, R_F, S, cfg)
    c = REEL.center
    inside = c + np.array([REEL.radius_m + 0.01, 0.0])  # in the keep-out ring, to the reel's +x side
    np.testing.assert_allclose(ctrl.keep_out(np.array([-0.02, 0.01, 0.1]), inside), [0.0, 0.01, 0.1])
    np.testing.assert_allclose(ctrl.keep_out(np.array([0.02, 0.01, 0.1]), inside), [0.02, 0.01, 0.1])  # outward: kept
    outside = c + np.array([REEL.radius_m + 0.05, 0.0])
    np.testing.assert_allclose(ctrl.keep_out(np.array([-0.02, 0.01, 0.1]), outside), [-0.02, 0.01, 0.1])
    capped = ctrl.capped(np.array([0.06, 0.08, 1.0]))
    assert np.linalg.norm(capped[:2]) == pytest.approx(0.03) and capped[2] == pytest.approx(0.3)
    np.testing.assert_allclose(capped[:2] / np.linalg.norm(capped[:2]), [0.6, 0.8])
    spacing = S[1] - S[0]
    kp = np.column_stack([np.linspace(-1.0, 0.0, N) * spacing * (N - 1), np.zeros(N)])
    kp[-1, 0] = kp[-2, 0] + spacing + 0.005  # the gripper 5 mm beyond the spacing from the next marker: taut
    taut = ctrl.not_pulling(np.array([0.02, 0.01, 0.0]), _obs(kp, kp[-1]))
    np.testing.assert_allclose(taut, [0.0, 0.01, 0.0])
    kp[-1, 0] = kp[-2, 0] + spacing  # not taut: untouched
    np.testing.assert_allclose(ctrl.not_pulling(np.array([0.02, 0.01, 0.0]), _obs(kp, kp[-1])), [0.02, 0.01, 0.0])


def test_the_guards_together_never_enter_the_reel_nor_pull():
    """Removing the pull along the end chord must not bring back a velocity into the reel (measured on reel_one pignn
    seed 0 before the fix: the gripper entered the keep-out ring at 2.5 cm/s and reached 1.5 cm inside the reel)."""
    cfg = WindingConfig(keepout_margin_m=0.02, taut_margin_m=0.003, speed_max_m_s=0.03)
    ctrl = WindingController(Recorder([0.0, 0.0, 0.0]), REEL, R_F, S, cfg)
    c, spacing = REEL.center, S[1] - S[0]
    grip = c + np.array([REEL.radius_m + 0.01, 0.0])  # in the ring, on the reel's +x side
    kp = np.tile(grip, (N, 1)) + np.outer(np.arange(N)[::-1], [0.0, -1.0]) * spacing  # a straight chain below it
    kp[-2] = grip + (spacing + 0.005) * np.array([-math.sqrt(0.5), -math.sqrt(0.5)])  # taut: the next marker down-left
    rng = np.random.default_rng(0)
    for _ in range(200):
        tw = np.r_[rng.uniform(-0.05, 0.05, 2), 0.0]
        out = ctrl.guarded(tw, _obs(kp, grip))
        n_reel = np.array([1.0, 0.0])
        chord = (kp[-1] - kp[-2]) / np.linalg.norm(kp[-1] - kp[-2])
        assert out[:2] @ n_reel >= -1e-12 and out[:2] @ chord <= 1e-12 and np.linalg.norm(out[:2]) <= 0.03 + 1e-12

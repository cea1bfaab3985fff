"""Settings in different files that must agree, checked when a trial is set up (each mismatch is one `ConfigError` line).

- Rates: the MPC's step ``dt_s`` (configs/controllers/mpc.yaml) is the loop's tick period ``1 / tick_hz``
  (configs/loop.yaml) — the MPC predicts one tick per step — and the robot's ``servo_hz`` (configs/robot.yaml) is a whole
  multiple of ``tick_hz`` (a tick streams a whole number of servo commands). The path driver and the predictors' data
  run at the loop's tick rate too (`coiler.path_driver.PathDriver` takes it from the loop config; a predictor's ``dt_s``
  is checked against the MPC's when it is loaded).
- Stretch: the MPC bounds the gripper's distance from the clip by ``overstretch_fraction · L`` through the half-plane
  tangent to that circle along the current clip→gripper direction, re-linearised every tick. Within one tick the gripper
  can slide along the tangent by up to s = |v_max|·dt, which puts it √(r² + s²) from the clip. The loop's protective stop
  (``overstretch_stop_fraction · L``) must lie beyond that, or sideways motion at the MPC's own limit stops the trial.
"""

from __future__ import annotations

import math
from pathlib import Path

from coiler.core.errors import ConfigError
from coiler.core.types import n_controls
from coiler.loop import LoopConfig
from controllers.config import MPCConfig

_REL_TOL = 1e-9


def check_rates(loop: LoopConfig, mpc: MPCConfig, servo_hz: float, configs: Path) -> None:
    """The MPC step equals the tick period and the servo rate is a whole multiple of the tick rate."""
    period = 1.0 / loop.tick_hz
    if abs(mpc.dt_s - period) > _REL_TOL * period:
        raise ConfigError(f"{configs / 'controllers' / 'mpc.yaml'}: field 'dt_s': expected the loop's tick period "
                          f"1/tick_hz = {period:g} s ({configs / 'loop.yaml'}: tick_hz {loop.tick_hz:g}), got {mpc.dt_s:g} s")
    steps = servo_hz * period
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(f"{configs / 'loop.yaml'}: field 'tick_hz': expected a whole divisor of the servo rate "
                          f"{servo_hz:g} Hz ({configs / 'robot.yaml'}: servo_hz), got {loop.tick_hz:g} Hz")


def sideways_reach_m(mpc: MPCConfig, fiber_length_m: float, dim: int) -> float:
    """The farthest clip–gripper distance one tick can reach from the MPC's stretch limit by moving along the tangent
    at the linear speed bound: √(r² + s²), r = overstretch_fraction·L, s = |twist_max[:d]|·dt_s."""
    n_u = n_controls(dim)
    if len(mpc.twist_max) not in (1, n_u):  # the MPC itself rejects this config with its own one-line error
        raise ConfigError(f"mpc config: field 'twist_max': expected 1 or {n_u} values (one per control input), got {len(mpc.twist_max)}")
    lin = mpc.twist_max * dim if len(mpc.twist_max) == 1 else mpc.twist_max[:dim]
    s = math.hypot(*lin) * mpc.dt_s
    r = mpc.overstretch_fraction * fiber_length_m
    return math.hypot(r, s)


def check_stretch(loop: LoopConfig, mpc: MPCConfig, fiber_length_m: float, dim: int, configs: Path) -> None:
    """The loop's overstretch stop lies beyond what the MPC's stretch bound lets the gripper reach in a tick."""
    reach = sideways_reach_m(mpc, fiber_length_m, dim)
    stop = loop.overstretch_stop_fraction * fiber_length_m
    if not reach < stop:
        raise ConfigError(
            f"{configs / 'controllers' / 'mpc.yaml'}: field 'overstretch_fraction': expected a margin below the loop's "
            f"protective stop ({configs / 'loop.yaml'}: overstretch_stop_fraction {loop.overstretch_stop_fraction:g}): "
            f"one tick of sideways motion at the MPC's limit {mpc.overstretch_fraction:g} L reaches "
            f"{reach / fiber_length_m:.4f} L on the {fiber_length_m:g} m fiber")

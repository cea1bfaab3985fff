"""Twist → jerk-limited UR5 joint commands at servo rate: `TwistMotion` per arm (implements
`coiler.core.interfaces.MotionGenerator`), `LockstepMotion` for a cell's arms (1..k, stepped in lockstep).

The TCP must stay in its plane (tool on the table) while the twist changes. Shaping each joint's velocity on its own
(jerk-limited per joint) does not do that: the joints reach their new speeds with different lags and the TCP leaves
its plane transiently (up to ~1.5 mm below it when a twist restarts from zero). So the twist itself is shaped in
Cartesian space and every servo cycle's joint velocity is the exact DLS image of the shaped twist.

Per servo cycle (dt = 1 / RobotConfig.servo_hz):
1. the full TCP twist target [v; ω] (table frame): a 6D twist as given; a planar twist (vx, vy, ωz) completed by
   feedback terms that hold the TCP height (at its value at `reset`) and keep the tool axis pointing down (table −z);
   both with the table floor: above the floor zone (``tcp_floor_m`` + ``floor_zone_m``) the TCP's downward speed is
   limited to ``floor_gain`` × its height above the zone (an exponential approach, slow enough for the shaping lag
   not to overshoot), inside the zone it is pushed up at ``floor_push_gain`` × the depth;
2. Cartesian shaping: a 6-DoF Ruckig (velocity interface, ``cartesian_synchronization``, phase by default: the twist
   moves on the straight line from old to new) moves the shaped twist towards that target within the Cartesian
   acceleration / jerk limits (``linear_*``, ``angular_*``; they set the twist-step lag, ~52 ms for a 0.04 m/s step
   with the shipped values, `coiler bench mpc`);
3. the shaped twist becomes joint velocities by damped least squares, q̇ = Jᵀ(JJᵀ + λ²I)⁻¹V, with the
   manipulability-based damping of Nakamura & Hanafusa (λ² = λ_max²(1 − w/w₀)² below w₀, w = √det(JJᵀ) = |det J| for
   the square UR5 Jacobian; above w₀, λ = 0 and this is the plain inverse), the Jacobian taken at the cycle's
   midpoint; the joint-velocity vector is scaled uniformly (the Cartesian direction is kept) to the velocity limits
   and, near a position limit, to the speed from which the joint can still brake before it (with `approach_scale` of
   its acceleration/jerk limits);
4. direct path (the normal case): that joint velocity is the command itself (positions by the trapezoid rule) when its
   first and second differences stay within the joint acceleration / jerk limits and every joint can still brake
   before its limits. If not, the cycle is retried with the Cartesian jerk at ½ and ¼ (the TCP stays on its path,
   only slower to change);
5. limit filter (when even that cannot be followed): Ruckig in joint space (velocity interface, ``synchronization``)
   moves the commanded joints towards the DLS velocity (with its rate as target acceleration, so it converges back
   onto the direct path), followed by the exact braking check on the position limits (skipped for joints farther
   from both limits than any stop from within the velocity limit needs): if from the new state some joint could no
   longer stop before `limit − position_margin_rad` with full acceleration/jerk, the cycle is recomputed as a
   per-joint time-optimal stop from the current (safe) state. By induction every command stays inside the limits.
   Status LIMITED says the filter bound (or step 3 scaled).
6. table-top hard limit (every command, whichever path made it: direct, limit filter, stop, error): the TCP height of
   the commanded joint positions (forward kinematics) must be ≥ ``tcp_limit_m`` (the table top + 0.01 mm as shipped).
   Steps 1-5 keep it there by braking early (the floor's approach limit), but the joint-space paths (the limit
   filter, the stops after an error or a protective stop) do not keep the TCP in its plane, and a closed loop on
   another processor rounds into other twists. So a command below the limit is projected onto it: the least joint
   change that lifts the TCP to the limit (Newton steps on the height's gradient, the z row of the Jacobian), the
   velocity sent stripped of its downward component. The generator's own velocity / acceleration state and the
   shaping go on unchanged (only the positions shift), so the push-up keeps ramping and the generator's velocities
   stay jerk-limited; the command stream's differences jump where a projection starts and ends: there the limit wins
   over smoothness. If the lifted state is not valid (joint or braking limits) the arm holds at the current command.
   It says so: status FLOOR (unless a stop or error is the worse status), and `floor_overrides` counts every changed
   command. A reset below the limit (a state a fault left) allows no command lower than the one before, until the
   TCP is above the limit again. Exact by construction: the check is on the positions actually sent.

The generator integrates its own commanded state (as a UR servo interface expects: the command stream must be
continuous); the measured state is read only at `reset`. The MPC does not model the shaping lag; the shipped learned
predictors were trained on data collected through the earlier joint-space shaping (~45 ms lag). `step` never raises:
a NaN or malformed twist yields a decelerating command (joint-space stop) and status ERROR; `stop()` latches a
protective stop (velocity target zero, jerk-limited joint-space braking) until `resume()` or `reset()`; the shaping
restarts from the twist the joints then make.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, RuckigError, Synchronization

from coiler.core.errors import CoilerError
from coiler.core.geometry import matrix_quat
from coiler.core.schemas import RobotConfig
from coiler.core.types import JointCommand, JointState, MotionStatus, Pose  # MotionStatus: re-exported, defined in the core
from coiler.core.ur5 import UR5Kinematics
from controllers.config import MotionConfig
from controllers.layout import ANGULAR, LINEAR, ControlLayout

_SYNC = {"phase": Synchronization.Phase, "time": Synchronization.Time, "none": Synchronization.No}


def stopping_distance(v: float, a: float, a_max: float, j_max: float) -> float:
    """Distance (≥ 0) a joint moving at speed v ≥ 0 with acceleration a needs to stop, time-optimal jerk-limited.

    A deceleration already present (a < 0) is ignored (treated as a = 0), which only over-estimates.
    Profile: jerk −J until the acceleration reaches −A (or a triangular peak), hold, jerk +J back to zero.
    Scalar on purpose: six joints per servo cycle are faster in plain floats than in numpy.
    """
    a = a if a > 0.0 else 0.0
    t0 = a / j_max
    s0 = v * t0 + 0.5 * a * t0 * t0 - j_max * t0**3 / 6.0
    v1 = v + a * a / (2.0 * j_max)
    if v1 >= a_max * a_max / j_max:
        return s0 + 0.5 * v1 * (v1 / a_max + a_max / j_max)
    return s0 + v1 * math.sqrt(v1 / j_max)


def braking_speed(s: float, a_max: float, j_max: float) -> float:
    """Largest speed (at zero acceleration) from which a joint stops within distance s (inverse of `stopping_distance`)."""
    if s <= 0.0:
        return 0.0
    if s < a_max**3 / j_max**2:  # the profile's peak deceleration stays below A
        return (s * s * j_max) ** (1.0 / 3.0)
    b = a_max * a_max / j_max
    return 0.5 * (-b + math.sqrt(b * b + 8.0 * a_max * s))


def _parse_twist(twist: object) -> tuple[float, ...] | None:
    """The twist as a tuple of 3 or 6 finite floats, else None."""
    try:
        tw = tuple(np.asarray(twist, dtype=float).reshape(-1).tolist())
    except (TypeError, ValueError):
        return None
    if len(tw) not in (3, 6) or not all(math.isfinite(v) for v in tw):
        return None
    return tw


_ZERO6 = [0.0] * 6
_JERK_TRIES = (1.0, 0.5, 0.25)  # Cartesian jerk fractions tried per cycle before the joint-space filter takes over


def ruckig_cycle(otg: Ruckig, inp: InputParameter, out: OutputParameter) -> Result:
    """One Ruckig cycle that never raises.

    Ruckig's Python binding raises `RuckigError` on some numerically hard synchronised inputs instead of returning an
    error result (measured: phase synchronisation of a twist step at ¼ of the Cartesian jerk, "error in step 2 ... for
    t sync", which ended a whole batch). Such a cycle is retried once without synchronisation (each component
    time-optimal on its own: the twist leaves the straight line for that cycle only, within the same limits); if that
    fails too it is `Result.Error`, which every caller already turns into its safe reaction. A result code the binding's
    `Result` enum lacks raises ValueError (measured: −101, the trajectory-duration error, for a twist target of 10⁴-10⁶
    m/s); that is `Result.Error` too.
    """
    try:
        return otg.update(inp, out)
    except RuckigError:
        pass
    except ValueError:
        return Result.Error
    sync = inp.synchronization
    if sync == Synchronization.No:
        return Result.Error
    inp.synchronization = Synchronization.No
    try:
        return otg.update(inp, out)
    except (RuckigError, ValueError):
        return Result.Error
    finally:
        inp.synchronization = sync


class TwistMotion:
    """Turns TCP twists into jerk-limited joint commands for the UR5 at `robot.servo_hz`.

    `step(twist)`: twist (3,) planar (vx, vy m/s, ωz rad/s) or (6,) full [vx, vy, vz, ωx, ωy, ωz], table frame.
    Returns the next `JointCommand` (positions rad (6,), velocities rad/s (6,)); `status` tells how it went.
    """

    def __init__(self, robot: RobotConfig, config: MotionConfig | None = None) -> None:
        self.robot = robot
        self.config = config or MotionConfig()
        self.dt_s = 1.0 / robot.servo_hz
        self.kinematics = UR5Kinematics(robot)
        lim = robot.limits
        self.q_min = np.array(lim.position_min_rad)
        self.q_max = np.array(lim.position_max_rad)
        self.v_max = np.array(lim.velocity_max_rad_s) * self.config.velocity_scale
        self.a_max = np.array(lim.acceleration_max_rad_s2) * self.config.acceleration_scale
        self.j_max = np.array(lim.jerk_max_rad_s3) * self.config.jerk_scale
        margin = self.config.position_margin_rad
        self._lo = [float(x) for x in self.q_min + margin]  # plain floats: the per-joint loops run at servo rate
        self._hi = [float(x) for x in self.q_max - margin]
        self._a = [float(x) for x in self.a_max]
        self._v = [float(x) for x in self.v_max]
        self._j = [float(x) for x in self.j_max]
        # Longest stop possible from within the robot's velocity limit at full acceleration: a joint farther than this
        # from both limits needs no braking check this cycle.
        self._v_lim = [float(x) for x in lim.velocity_max_rad_s]
        self._far = [stopping_distance(self._v_lim[i], self._a[i], self._a[i], self._j[i]) for i in range(6)]
        self._otg = Ruckig(6, self.dt_s)
        self._inp = InputParameter(6)
        self._out = OutputParameter(6)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.max_velocity = list(np.array(lim.velocity_max_rad_s))  # unused by the velocity interface; kept valid
        self._inp.max_acceleration = list(self.a_max)
        self._inp.max_jerk = list(self.j_max)
        self._sync = _SYNC[self.config.synchronization]
        self._stopped = False
        self._ready = False
        # Cartesian twist shaping: one Ruckig (velocity interface) on the 6 components of the full twist target [v; ω]
        # (a planar twist with its height / tilt feedback); its state is the shaped twist, live while following twists.
        c = self.config
        self._cotg = Ruckig(6, self.dt_s)
        self._cinp = InputParameter(6)
        self._cout = OutputParameter(6)
        self._cinp.control_interface = ControlInterface.Velocity
        self._cinp.max_velocity = [1e3] * 6  # unused by the velocity interface; kept valid
        self._cinp.max_acceleration = [c.linear_acceleration_max_m_s2] * 3 + [c.angular_acceleration_max_rad_s2] * 3
        self._cart_jerk = [c.linear_jerk_max_m_s3] * 3 + [c.angular_jerk_max_rad_s3] * 3
        self._cinp.max_jerk = self._cart_jerk
        self._cinp.synchronization = _SYNC[c.cartesian_synchronization]
        self._cart_live = False
        self._target_prev: list[float] | None = None  # the previous direct target (its rate feeds the limit filter)
        self._v_prev = [0.0] * 6  # commanded joint velocity one cycle earlier (the direct path's difference checks)
        self.direct = False  # the last command was the direct DLS velocity (the joint-space filter did not bind)
        self._height_ref_m = 0.0
        # The table-top hard limit: the lowest TCP height the next command may have (the limit, or the commanded height
        # if a reset started lower: then no command goes lower than the one before).
        self._z_allowed = self.config.tcp_limit_m
        self._q_min_l = [float(x) for x in self.q_min]
        self._q_max_l = [float(x) for x in self.q_max]
        self.floor_overrides = 0  # servo commands the hard limit changed (since `reset`)
        self._overrode = False  # the last command was changed by the hard limit
        self.status = MotionStatus.ERROR
        self.manipulability = float("nan")
        self.acceleration = np.zeros(6)

    # --- set-up ---------------------------------------------------------------------------------------------
    def reset(self, state: JointState) -> None:
        """Start from the measured joint state (rad, rad/s; acceleration taken as zero); clears a protective stop.

        Raises `CoilerError` if the state is not finite or lies outside the joint position limits.
        """
        q = np.asarray(state.positions_rad, dtype=float)
        qd = np.asarray(state.velocities_rad_s, dtype=float)
        if q.shape != (6,) or qd.shape != (6,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise CoilerError("motion reset: joint state must be 6 finite positions and velocities")
        bad = np.flatnonzero((q < self.q_min) | (q > self.q_max))
        if bad.size:
            i = int(bad[0])
            raise CoilerError(f"motion reset: joint {i} at {q[i]:.4f} rad is outside its limits [{self.q_min[i]}, {self.q_max[i]}]")
        self._inp.current_position = list(q)
        self._inp.current_velocity = list(np.clip(qd, -self.v_max, self.v_max))
        self._inp.current_acceleration = [0.0] * 6
        self._inp.target_velocity = [0.0] * 6
        self._inp.target_acceleration = [0.0] * 6
        self._height_ref_m = float(self.kinematics.tcp_pose(q)[2, 3])
        self._z_allowed = min(self.config.tcp_limit_m, self.kinematics.tcp_rows(q)[2][3])
        self.floor_overrides = 0
        self._overrode = False
        self._v_prev = list(self._inp.current_velocity)
        self._stopped = False
        self._cart_live = False
        self._ready = True
        self.status = MotionStatus.OK
        self.acceleration = np.zeros(6)

    def stop(self) -> None:
        """Protective stop: from now on the velocity target is zero (jerk-limited, on-path braking) until `resume()`."""
        self._stopped = True

    def resume(self) -> None:
        """Release a protective stop; the next `step` follows twists again."""
        self._stopped = False

    @property
    def stopped(self) -> bool:
        """True while a protective stop is latched."""
        return self._stopped

    @property
    def height_ref_m(self) -> float:
        """TCP height (table frame z, m) that planar twists hold: the height at `reset`."""
        return self._height_ref_m

    def commanded_positions(self) -> np.ndarray:
        """The current commanded joint positions (6,) rad."""
        return np.array(self._inp.current_position)

    def commanded_velocities(self) -> np.ndarray:
        """The current commanded joint velocities (6,) rad/s."""
        return np.array(self._inp.current_velocity)

    # --- state (evaluation: `coiler.bench.jacobian` perturbs a trial's state and goes back) ----------------------
    _STATE = ("_stopped", "_ready", "_cart_live", "_target_prev", "_v_prev", "direct", "_height_ref_m", "status",
              "manipulability", "acceleration")
    _RUCKIG_STATE = ("current_position", "current_velocity", "current_acceleration", "target_velocity",
                     "target_acceleration", "max_jerk", "synchronization")

    def snapshot(self) -> dict:
        """The generator's whole state (its commanded joint state, the shaped twist and the bookkeeping of both
        shapers), for `restore`."""
        return {"attrs": {k: copy.deepcopy(getattr(self, k)) for k in self._STATE},
                "inp": {k: copy.copy(getattr(self._inp, k)) for k in self._RUCKIG_STATE},
                "cinp": {k: copy.copy(getattr(self._cinp, k)) for k in self._RUCKIG_STATE}}

    def restore(self, snap: dict) -> None:
        """Go back to a `snapshot`. The Ruckig instances are rebuilt: they then recompute from the restored input,
        as they do on every cycle whose input changed."""
        for k, v in snap["attrs"].items():
            setattr(self, k, copy.deepcopy(v))
        for name, values in (("_inp", snap["inp"]), ("_cinp", snap["cinp"])):
            for k, v in values.items():
                setattr(getattr(self, name), k, copy.copy(v))
        self._otg = Ruckig(6, self.dt_s)
        self._cotg = Ruckig(6, self.dt_s)

    # --- hot path -------------------------------------------------------------------------------------------
    def step(self, twist: np.ndarray) -> JointCommand:
        """One servo cycle: the next joint command towards the TCP twist. Never raises once `reset` has been called."""
        if not self._ready:
            # A set-up mistake, not a runtime fault: without a start state no command is safe (any would be a jump).
            raise CoilerError("motion: step() called before reset(joint_state)")
        tw = _parse_twist(twist)
        if tw is None:
            self._cart_live = False
            return self._advance(_ZERO6, self._sync, MotionStatus.ERROR, direct=False)
        if self._stopped:
            self._cart_live = False
            return self._advance(_ZERO6, self._sync, MotionStatus.STOPPED, direct=False)
        q = np.array(self._inp.current_position)
        qd = np.array(self._inp.current_velocity)
        # Jacobian at the cycle's midpoint (q advanced half a cycle at the current velocity): second-order hold error.
        T, J = self.kinematics.tcp_pose_and_jacobian(q + qd * (0.5 * self.dt_s))
        cinp = self._cinp
        if not self._cart_live:
            # (Re)start the shaping from the twist the commanded joints make now.
            cinp.current_velocity = (J @ qd).tolist()
            cinp.current_acceleration = [0.0] * 6
            cinp.current_position = [0.0] * 6
            self._target_prev = None
            self._cart_live = True
        cinp.target_velocity = self._full_twist(tw, T).tolist()
        v0, a0 = cinp.current_velocity, cinp.current_acceleration
        target: list[float] = _ZERO6
        status = MotionStatus.ERROR
        for scale in _JERK_TRIES:
            # Where the joint limits cannot follow the shaped twist this cycle, shape it more gently (lower Cartesian
            # jerk) before handing over to the joint-space limit filter: the TCP then stays on the Cartesian path.
            cinp.current_velocity, cinp.current_acceleration = v0, a0
            cinp.max_jerk = [j * scale for j in self._cart_jerk]
            if ruckig_cycle(self._cotg, cinp, self._cout) not in (Result.Working, Result.Finished):
                self._cart_live = False
                return self._advance(_ZERO6, self._sync, MotionStatus.ERROR, direct=False)
            target, status = self._joint_velocity_target(np.array(self._cout.new_velocity), q, J)
            cmd = self._direct(target)
            if cmd is not None:
                self._cout.pass_to_input(cinp)
                cinp.current_position = [0.0] * 6  # the shaping needs no pose: keep the integrated position from growing
                self._target_prev = list(target)
                self.status = status
                self.direct = True
                if self._overrode:
                    self._after_override()
                return cmd
        self._cout.pass_to_input(cinp)
        cinp.current_position = [0.0] * 6
        if status is MotionStatus.OK:
            status = MotionStatus.LIMITED  # the joint limits shape this command (the filter below binds)
        return self._advance(target, self._sync, status, direct=True)

    def _after_override(self) -> None:
        """After the hard limit changed a command: status FLOOR.

        Nothing restarts: the shaping and the generator's velocity state go on (see `_floor_projection`). Restarting
        them from the projected state every such cycle reset their accelerations, so near a singularity the vertical
        speed never ramped up towards the floor's push-up and the limit bound for seconds (measured: 1300-1700 cycles
        in each of two tune_1p0_bend trials).
        """
        self.direct = False
        if self.status in (MotionStatus.OK, MotionStatus.SINGULAR, MotionStatus.LIMITED):
            self.status = MotionStatus.FLOOR

    def _floor_vz(self, vz: float, z: float) -> float:
        """The TCP's vertical speed with the floor's approach limit / push-up (m/s) at TCP height z."""
        cfg = self.config
        room = cfg.tcp_floor_m + cfg.floor_zone_m - z  # > 0 inside the zone
        return max(vz, min((cfg.floor_push_gain if room > 0.0 else cfg.floor_gain) * room, cfg.feedback_speed_max))

    def _full_twist(self, tw: tuple[float, ...], T: np.ndarray) -> np.ndarray:
        """The 6D TCP twist at TCP pose T (4, 4); planar twists get the height / tilt feedback; both the floor limit."""
        if len(tw) == 6:
            V = np.array(tw)
            V[2] = self._floor_vz(float(V[2]), float(T[2, 3]))
            return V
        cfg = self.config
        vz = min(max(cfg.height_gain * (self._height_ref_m - float(T[2, 3])), -cfg.feedback_speed_max), cfg.feedback_speed_max)
        vz = self._floor_vz(vz, float(T[2, 3]))
        ax, ay, az = float(T[0, 2]), float(T[1, 2]), float(T[2, 2])
        cx, cy = -ay, ax  # tool axis × (0, 0, −1): the rotation axis that turns the tool down
        sin_t = math.hypot(cx, cy)
        wx = wy = 0.0
        if sin_t > 1e-12:
            gain = cfg.tilt_gain * math.atan2(sin_t, -az) / sin_t
            wx, wy = gain * cx, gain * cy
            rate = math.hypot(wx, wy)
            if rate > cfg.feedback_rate_max:
                wx, wy = wx * cfg.feedback_rate_max / rate, wy * cfg.feedback_rate_max / rate
        return np.array([tw[0], tw[1], vz, wx, wy, tw[2]])

    def _joint_velocity_target(self, V: np.ndarray, q: np.ndarray, J: np.ndarray) -> tuple[list[float], MotionStatus]:
        """Damped-least-squares joint velocities for V at q with TCP Jacobian J, scaled to the velocity and position-approach limits."""
        cfg = self.config
        status = MotionStatus.OK
        # J is square: √det(JJᵀ) = |det J|, and away from singularities DLS is the plain inverse.
        w = abs(float(np.linalg.det(J)))
        self.manipulability = w
        try:
            if w < cfg.manipulability_threshold:
                lam2 = cfg.damping_max**2 * (1.0 - w / cfg.manipulability_threshold) ** 2
                status = MotionStatus.SINGULAR
                qd = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), V)
            else:
                qd = np.linalg.solve(J, V)
        except np.linalg.LinAlgError:
            return _ZERO6, MotionStatus.ERROR
        qd_l = qd.tolist()
        if not all(math.isfinite(v) for v in qd_l):
            return _ZERO6, MotionStatus.ERROR
        vmax = self._v
        ratio = max(abs(qd_l[i]) / vmax[i] for i in range(6))
        scale = 1.0 / ratio if ratio > 1.0 else 1.0
        q = q.tolist()
        # Approach caps: towards a limit no faster than what brakes with a fraction of the limits.
        k = cfg.approach_scale
        for i in range(6):
            speed = abs(qd_l[i]) * scale
            if speed == 0.0:
                continue
            room = self._hi[i] - q[i] if qd_l[i] > 0.0 else q[i] - self._lo[i]
            cap = braking_speed(room, k * self._a[i], k * self._j[i])
            if speed > cap:
                scale *= cap / speed
        if scale < 1.0 and status is MotionStatus.OK:
            status = MotionStatus.LIMITED
        return [v * scale for v in qd_l], status

    def _advance(self, target: list[float], sync: Synchronization, status: MotionStatus, direct: bool) -> JointCommand:
        """Next joint command towards the joint-velocity target (6 floats).

        direct: take the target itself as the next commanded velocity (positions by the trapezoid rule) when its first
        and second differences stay within the acceleration / jerk limits and the braking check passes; the
        Cartesian shaping makes this the normal case, and then the TCP follows the shaped twist exactly. Otherwise
        (or not direct) the limit filter: a Ruckig cycle towards the target, with the exact braking check.
        """
        inp, out = self._inp, self._out
        prev = self._target_prev if direct else None
        self._target_prev = list(target) if direct else None
        self.direct = False
        inp.target_velocity = target
        # A moving direct target (the shaped twist through DLS) is handed on with its rate, so that Ruckig converges
        # onto its trajectory and the direct path can take over again.
        inp.target_acceleration = [0.0] * 6 if prev is None else [
            min(max((target[i] - prev[i]) / self.dt_s, -self._a[i]), self._a[i]) for i in range(6)]
        inp.synchronization = sync
        result = ruckig_cycle(self._otg, inp, out)
        if result not in (Result.Working, Result.Finished) or not self._can_stop(out.new_position, out.new_velocity, out.new_acceleration):
            # Per-joint time-optimal stop from the current state, which passed this check in the previous cycle.
            if status is MotionStatus.OK or status is MotionStatus.SINGULAR:
                status = MotionStatus.LIMITED
            inp.target_velocity = [0.0] * 6
            inp.target_acceleration = [0.0] * 6
            inp.synchronization = Synchronization.No
            result = ruckig_cycle(self._otg, inp, out)
            if result not in (Result.Working, Result.Finished):
                self.status = MotionStatus.ERROR
                self._v_prev = list(inp.current_velocity)
                self._overrode = False  # the current commanded state again: it passed the hard limit when it was sent
                return JointCommand(positions_rad=np.array(inp.current_position), velocities_rad_s=np.array(inp.current_velocity))
        self._v_prev = list(inp.current_velocity)
        cmd = self._emit(out.new_position, out.new_velocity, out.new_acceleration)
        self.status = status
        if self._overrode:
            self._after_override()
        return cmd

    def _direct(self, target: list[float]) -> JointCommand | None:
        """The command with velocity = target if within every limit, else None.

        Checked as the command stream is judged: velocity, first difference / dt (acceleration), second difference / dt²
        (jerk), and that every joint can still brake before its position limit. The commanded acceleration handed on to
        the limit filter is the last first difference (the mean over the cycle), which keeps the differences within
        the limits across a switch to Ruckig too.
        """
        inp, dt = self._inp, self.dt_s
        p, v, v_prev = inp.current_position, inp.current_velocity, self._v_prev
        a_new = [0.0] * 6
        p_new = [0.0] * 6
        for i in range(6):
            vi = target[i]
            if abs(vi) > self._v[i]:
                return None
            ai = (vi - v[i]) / dt
            if abs(ai) > self._a[i] or abs(ai - (v[i] - v_prev[i]) / dt) > self._j[i] * dt:
                return None
            a_new[i] = ai
            p_new[i] = p[i] + 0.5 * dt * (v[i] + vi)
        if not self._can_stop(p_new, target, a_new):
            return None
        self._v_prev = list(v)
        return self._emit(p_new, list(target), a_new)

    def _emit(self, p: list[float], v: list[float], a: list[float]) -> JointCommand:
        """Make (p, v, a) the commanded state and its command, after the table-top hard limit (`_floor_projection`).

        Every command leaves through here (or repeats the current commanded state, which passed it): the limit is
        checked on the commanded joint positions themselves, by forward kinematics.
        """
        self._overrode = False
        z = self.kinematics.tcp_rows(p)[2][3]
        v_sent = v
        if not z >= self._z_allowed:  # (a NaN position fails too)
            p, v, a, v_sent, z = self._floor_projection(p, v, a)
            self._overrode = True
            self.floor_overrides += 1
        self._z_allowed = min(self.config.tcp_limit_m, z)
        inp = self._inp
        inp.current_position = list(p)
        inp.current_velocity = list(v)
        inp.current_acceleration = list(a)
        self.acceleration = np.array(a)
        return JointCommand(positions_rad=np.array(p), velocities_rad_s=np.array(v_sent))

    def _floor_projection(self, p: list[float], v: list[float], a: list[float]) -> tuple[list, list, list, list, float]:
        """(position, velocity, acceleration, velocity sent, TCP height) with the position lifted onto the limit.

        The position: the least joint change that lifts the TCP to the limit, by Newton steps along the gradient of
        the TCP height (the z row of the Jacobian), aimed a hair above the limit so that rounding cannot leave it just
        below. The generator's velocity and acceleration go on unchanged, so its jerk-limited evolution (and the
        floor's push-up ramping in it) is not restarted; only the positions are shifted, by that cycle's deficit. The
        velocity sent loses its downward component (the command itself does not move the TCP down, to first order),
        rescaled to the velocity limit if that raised a joint above it. The result is checked by forward kinematics,
        against the joint position limits and the joint braking check; if any fails the arm holds at the current
        commanded state (which passed the limit when it was sent): zero velocity, the same position.
        """
        floor = self._z_allowed
        goal = floor + 1e-9
        q = list(p)
        for _ in range(6):
            T, J = self.kinematics.tcp_pose_and_jacobian(q)
            z = float(T[2, 3])
            if z >= goal or not math.isfinite(z):
                break
            g = J[2].tolist()
            gg = sum(x * x for x in g)
            if not gg > 1e-12:
                break
            k = (goal - z) / gg
            q = [qi + k * gi for qi, gi in zip(q, g)]
        z = self.kinematics.tcp_rows(q)[2][3]
        g = self.kinematics.tcp_pose_and_jacobian(q)[1][2].tolist()
        gg = sum(x * x for x in g)
        ok = z >= floor and gg > 1e-12 and all(lo <= x <= hi for x, lo, hi in zip(q, self._q_min_l, self._q_max_l))
        if ok:
            down = min(0.0, sum(gi * vi for gi, vi in zip(g, v))) / gg
            sent = [vi - down * gi for vi, gi in zip(v, g)]
            ratio = max(abs(sent[i]) / self._v[i] for i in range(6))
            if ratio > 1.0:
                sent = [x / ratio for x in sent]
            ok = all(math.isfinite(x) for x in sent) and self._can_stop(q, v, a)
        if not ok:
            q = list(self._inp.current_position)
            z = self.kinematics.tcp_rows(q)[2][3]
            self._v_prev = [0.0] * 6
            return q, [0.0] * 6, [0.0] * 6, [0.0] * 6, z
        return q, list(v), list(a), sent, z

    def _can_stop(self, p: list[float], v: list[float], a: list[float]) -> bool:
        """True if every joint can still brake before its (margin-reduced) position limit from state (p, v, a)."""
        lo, hi, far = self._lo, self._hi, self._far
        for i in range(6):
            pi = p[i]
            if lo[i] + far[i] < pi < hi[i] - far[i] and -self._v_lim[i] <= v[i] <= self._v_lim[i]:
                continue  # farther from both limits than any stop from within the velocity limit needs
            if v[i] > 0.0 or a[i] > 0.0:
                if pi + stopping_distance(max(v[i], 0.0), a[i], self._a[i], self._j[i]) > hi[i]:
                    return False
            if v[i] < 0.0 or a[i] < 0.0:
                if pi - stopping_distance(max(-v[i], 0.0), -a[i], self._a[i], self._j[i]) < lo[i]:
                    return False
        return True


_SEVERITY = {MotionStatus.OK: 0, MotionStatus.SINGULAR: 1, MotionStatus.LIMITED: 2, MotionStatus.FLOOR: 3, MotionStatus.STOPPED: 4,
             MotionStatus.ERROR: 5}
_BAD = (math.nan,) * 6  # a twist each TwistMotion rejects: its decelerating (joint-space stop) command


def worst_status(statuses: Sequence[MotionStatus]) -> MotionStatus:
    """The most severe of the arms' statuses (OK < SINGULAR < LIMITED < FLOOR < STOPPED < ERROR)."""
    return max(statuses, key=_SEVERITY.__getitem__)


def tcp_pose(kinematics: UR5Kinematics, q) -> Pose:
    """The TCP `Pose` (table frame) of an arm at joint angles q (6,) rad."""
    T = kinematics.tcp_pose(q)
    return Pose(position_m=T[:3, 3].copy(), quaternion_xyzw=matrix_quat(T[:3, :3]))


class LockstepMotion:
    """The motion generator of every cell: one `TwistMotion` per arm, stepped in lockstep, ``step(u)`` → one
    `JointCommand` per arm (arm 0 first).

    ``layout`` (`controllers.layout.ControlLayout`; None: every arm with the full twist) says which part of u is each
    arm's twist: (vx, vy, ωz) of an arm on the table (its height and tool tilt held by `TwistMotion`'s feedback) or the
    full (v, ω); each is given in the table frame (each arm's `RobotConfig` base mount places its DH frame 0 there).
    Each arm's generator holds the table-top hard limit on its own commands (``tcp_limit_m``: no servo command puts
    that arm's TCP below it; `TwistMotion._emit`). The fiber is held by every arm, so the arms act together on faults: a
    malformed control (wrong length, NaN) makes every arm decelerate (each a joint-space stop, status ERROR); an
    internal error of one arm's generator on a valid twist latches a protective stop of all (one arm braking while
    another goes on would pull the fiber), as does `stop()`. All arms must share the servo rate. `status` is the worst
    of the arms' statuses (`statuses` per arm).
    """

    def __init__(self, arms: Sequence[RobotConfig], config: MotionConfig | None = None, layout: ControlLayout | None = None) -> None:
        layout = ControlLayout.uniform(LINEAR + ANGULAR, len(arms)) if layout is None else layout
        if len(arms) != layout.n_arms:
            raise CoilerError(f"motion: expected {layout.n_arms} arms (the control layout's), got {len(arms)}")
        bad = [a.components for a in layout.arms if len(a.components) not in (3, 6) or a.rotation not in (("wz_rad_s",), ANGULAR)]
        if bad:
            raise CoilerError(f"motion: an arm's twist must be (vx, vy, wz) or the full twist, got {list(bad[0])}")
        rates = {float(a.servo_hz) for a in arms}
        if len(rates) != 1:
            raise CoilerError(f"motion: the arms' servo_hz differ ({sorted(rates)}); lockstep needs one rate")
        self.layout = layout
        self.arms = tuple(TwistMotion(a, config) for a in arms)
        self.kinematics = tuple(m.kinematics for m in self.arms)
        self.dt_s = self.arms[0].dt_s
        self.statuses = tuple(m.status for m in self.arms)
        self.status = MotionStatus.ERROR

    def reset(self, states: Sequence[JointState]) -> None:
        """Start every arm from its measured joint state (arm 0 first); clears a protective stop.

        Raises `CoilerError` for a wrong number of states or a state `TwistMotion.reset` rejects (naming the arm).
        """
        if len(states) != len(self.arms):
            raise CoilerError(f"motion reset: expected {len(self.arms)} joint states, got {len(states)}")
        for i, (motion, state) in enumerate(zip(self.arms, states)):
            try:
                motion.reset(state)
            except CoilerError as err:
                raise CoilerError(f"arm {i}: {err}") from None
        self._update_status()

    def stop(self) -> None:
        """Protective stop of every arm (jerk-limited braking on its path) until `resume()` or `reset()`."""
        for m in self.arms:
            m.stop()

    def resume(self) -> None:
        """Release a protective stop of every arm."""
        for m in self.arms:
            m.resume()

    @property
    def stopped(self) -> bool:
        """True while a protective stop is latched (on any arm)."""
        return any(m.stopped for m in self.arms)

    @property
    def floor_overrides(self) -> int:
        """Servo commands (every arm, since `reset`) the table-top hard limit changed (`TwistMotion._emit`)."""
        return sum(m.floor_overrides for m in self.arms)

    def tcp_poses(self, states: Sequence[JointState]) -> tuple[Pose, ...]:
        """The TCP poses (table frame) from measured joint states, by each arm's kinematics (no simulator)."""
        return tuple(tcp_pose(k, s.positions_rad) for k, s in zip(self.kinematics, states))

    def commanded_positions(self) -> np.ndarray:
        """(k, 6) the arms' current commanded joint positions (rad)."""
        return np.stack([m.commanded_positions() for m in self.arms])

    def commanded_velocities(self) -> np.ndarray:
        """(k, 6) the arms' current commanded joint velocities (rad/s)."""
        return np.stack([m.commanded_velocities() for m in self.arms])

    def step(self, u: np.ndarray) -> tuple[JointCommand, ...]:
        """One servo cycle of every arm towards u (n_u,), the arms' twists in layout order. Never raises after `reset`."""
        try:
            uv = np.asarray(u, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            uv = None
        valid = uv is not None and uv.shape == (self.layout.n_u,) and bool(np.all(np.isfinite(uv)))
        twists = self.layout.per_arm(uv) if valid else (_BAD,) * len(self.arms)  # invalid: every arm decelerates, ERROR
        cmds = tuple(m.step(t) for m, t in zip(self.arms, twists))
        if valid and any(m.status is MotionStatus.ERROR for m in self.arms):
            self.stop()  # one arm's generator failed on a valid twist: every arm brakes from the next cycle on
        self._update_status()
        return cmds

    def snapshot(self) -> tuple:
        """Every arm's generator state (`TwistMotion.snapshot`), for `restore`."""
        return tuple(m.snapshot() for m in self.arms), self.statuses, self.status

    def restore(self, snap: tuple) -> None:
        """Go back to a `snapshot`."""
        arms, self.statuses, self.status = snap
        for m, s in zip(self.arms, arms):
            m.restore(s)

    def _update_status(self) -> None:
        self.statuses = tuple(m.status for m in self.arms)
        self.status = worst_status(self.statuses)

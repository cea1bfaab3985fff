"""Where a predictive shape controller gets its local model Ẋ ≈ f0 + J·(u − u_ref) from, each tick.

The MPC is the same for every method of the paper's tables; what differs is the model it is given:

- `PredictorSource` — a learned predictor (the PIGNN, or the same network trained without the physics loss) linearised at the
  current history and the previous twist through its prediction-and-Jacobian method ("Ours", "Ours (w/o physical)");
  `PosedPredictorSource` also hands it both gripper poses (the two-arm cell's 3D rod, "Pure physical").
- `OnlineJacobianSource` — no offline model: a quasi-static Jacobian (f0 = 0) first *probed* by moving the gripper along each
  control direction in turn, then refined every tick by a Broyden rank-one update from the observed keypoint velocities
  ("Online learning", after Navarro-Alarcon et al.).
- `ResidualSource` — a learned predictor plus an online Broyden-updated correction of its Jacobian ("GNN + Online Residual").
- `ConstantJacobianSource` — a fixed offline-fitted Jacobian, f0 = 0 ("FKM + MPC": a forward kinematic model learned offline
  and not updated online).

Shapes: N keypoints of dimension d, n_u controls; f0 (N*d,) m/s; J (N*d, n_u).
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from coiler.core.interfaces import Predictor
from coiler.core.types import Observation


class JacobianSource(Protocol):
    history_len: int  # perceived states the source needs in Observation.history_m (>= 2: observed velocities)

    def reset(self) -> None: ...

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """Return (f0 (N*d,), J (N*d, n_u), info) at the observation, linearised at the control u_ref."""
        ...

    def probe(self, obs: Observation) -> np.ndarray | None:
        """A twist to apply instead of planning (exploration), or None to plan."""
        ...


def _observed_velocity(obs: Observation, dt_s: float) -> np.ndarray | None:
    if obs.history_m.shape[0] < 2:
        return None
    return ((obs.history_m[-1] - obs.history_m[-2]) / dt_s).reshape(-1)


class PredictorSource:
    """Linearise a learned predictor (any object with ``jacobian(history, control) -> (f0, J)``)."""

    def __init__(self, predictor: Predictor) -> None:
        self.predictor = predictor
        self.history_len = max(2, int(predictor.m) + 1)

    def reset(self) -> None:
        pass

    def probe(self, obs: Observation) -> np.ndarray | None:
        return None

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        t0 = time.perf_counter()
        f0, jac = self.predictor.jacobian(obs.history_m, u_ref)
        return np.asarray(f0, float).reshape(-1), np.asarray(jac, float), {"predict_ms": (time.perf_counter() - t0) * 1e3}


class PosedPredictorSource(PredictorSource):
    """A predictor that also needs both gripper poses each tick (the two-arm cell's 3D rod: ``set_grippers(poses)``,
    and ``reset()`` at a trial's start); the poses come from `coiler.core.types.Observation.grippers`."""

    def reset(self) -> None:
        self.predictor.reset()

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        self.predictor.set_grippers(obs.grippers)
        return super().linearize(obs, u_ref)


class BroydenJacobian:
    """Rank-one (Broyden) estimate of J in Ẋ ≈ J·u from observed (u, Ẋ) pairs.

    ``scale`` (n_u,) makes the control components commensurate (m/s vs rad/s); ``gain`` in (0, 1] is the update step;
    updates are skipped when the control was too small to be informative.
    """

    def __init__(self, n_out: int, n_u: int, gain: float = 0.3, scale: np.ndarray | None = None, min_norm: float = 1e-3) -> None:
        self.J = np.zeros((n_out, n_u))
        self.gain = gain
        self.scale = np.ones(n_u) if scale is None else np.asarray(scale, float)
        self.min_norm = min_norm

    def update(self, u: np.ndarray, xdot: np.ndarray, residual_of: np.ndarray | None = None) -> None:
        us = u / self.scale
        n2 = float(us @ us)
        if n2 < self.min_norm**2:
            return
        pred = self.J @ u if residual_of is None else residual_of + self.J @ u
        self.J += self.gain * np.outer(xdot - pred, us / self.scale) / n2


class OnlineJacobianSource:
    """Probe-then-Broyden quasi-static Jacobian; f0 = 0. Probing costs ``2·n_u·probe_ticks`` ticks at the start, the
    components in ``probe_order`` (default 0, 1, …)."""

    history_len = 2

    def __init__(self, n_out: int, n_u: int, dt_s: float, probe_twist: np.ndarray, probe_ticks: int = 2, gain: float = 0.3,
                 probe_order: list[int] | None = None) -> None:
        self.n_out, self.n_u, self.dt_s = n_out, n_u, dt_s
        self.probe_twist = np.asarray(probe_twist, float)
        self.probe_ticks = probe_ticks
        self.gain = gain
        self.probe_order = list(range(n_u)) if probe_order is None else [int(i) for i in probe_order]
        if sorted(self.probe_order) != list(range(n_u)):
            raise ValueError(f"probe_order must be a permutation of 0..{n_u - 1}, got {self.probe_order}")
        self.reset()

    def reset(self) -> None:
        self.est = BroydenJacobian(self.n_out, self.n_u, self.gain, scale=self.probe_twist)
        self._tick = 0
        self._probe_log: list[tuple[np.ndarray, np.ndarray]] = []

    def _probe_schedule(self, k: int) -> np.ndarray | None:
        total = 2 * self.n_u * self.probe_ticks
        if k >= total:
            return None
        slot, rest = divmod(k, 2 * self.probe_ticks)
        axis = self.probe_order[slot]
        u = np.zeros(self.n_u)
        u[axis] = self.probe_twist[axis] * (1.0 if rest < self.probe_ticks else -1.0)
        return u

    def probe(self, obs: Observation) -> np.ndarray | None:
        xdot = _observed_velocity(obs, self.dt_s)
        prev = obs.previous_twist
        if xdot is not None and self._tick > 0:
            if self._probe_schedule(self._tick - 1) is not None:
                self._probe_log.append((prev.copy(), xdot))
                if self._probe_schedule(self._tick) is None:  # probing done: least-squares fit of J
                    U = np.stack([u for u, _ in self._probe_log])
                    X = np.stack([x for _, x in self._probe_log])
                    self.est.J = np.linalg.lstsq(U, X, rcond=None)[0].T
            else:
                self.est.update(prev, xdot)
        u = self._probe_schedule(self._tick)
        self._tick += 1
        return u

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        J = self.est.J
        return J @ u_ref, J.copy(), {}


class ResidualSource:
    """A learned predictor plus a residual ΔJ·u learned online: Ẋ ≈ f(history, u) + ΔJ·u.

    ΔJ is Broyden-updated from the difference between the observed keypoint velocity and the base model's prediction at
    the applied control, only from informative ticks (scaled twist ≥ ``min_scaled_twist``) and bounded in norm relative
    to the base Jacobian; the linearisation at u_ref is then f0 + ΔJ·u_ref and J + ΔJ.
    """

    def __init__(self, predictor: Predictor, n_out: int, n_u: int, dt_s: float, scale: np.ndarray, gain: float = 0.1,
                 min_scaled_twist: float = 0.5, max_ratio: float = 0.3) -> None:
        self.base = PredictorSource(predictor)
        self.history_len = self.base.history_len
        self.n_out, self.n_u, self.dt_s, self.scale, self.gain = n_out, n_u, dt_s, np.asarray(scale, float), gain
        self.min_scaled_twist = min_scaled_twist
        self.max_ratio = max_ratio
        self.reset()

    def reset(self) -> None:
        self.corr = BroydenJacobian(self.n_out, self.n_u, self.gain, scale=self.scale, min_norm=self.min_scaled_twist)
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _bound(self, J_base: np.ndarray) -> None:
        """Keep ‖ΔJ‖_F ≤ max_ratio·‖J_base‖_F: with unmodelled lag and perception fill-ins in the observed velocities an
        unbounded correction drifted (case4 seed 0: the error grew back from 8.7 to 20 cm; bounded at 0.3: success)."""
        limit = self.max_ratio * float(np.linalg.norm(J_base))
        norm = float(np.linalg.norm(self.corr.J))
        if norm > limit:
            self.corr.J *= limit / norm if norm > 0 else 0.0

    def probe(self, obs: Observation) -> np.ndarray | None:
        return None

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        xdot = _observed_velocity(obs, self.dt_s)
        if self._last is not None and xdot is not None:
            f0_prev, J_prev, u_prev = self._last
            self.corr.update(obs.previous_twist, xdot, residual_of=f0_prev + J_prev @ (obs.previous_twist - u_prev))
        f0, J, info = self.base.linearize(obs, u_ref)
        self._bound(J)
        self._last = (f0, J, u_ref.copy())
        return f0 + self.corr.J @ u_ref, J + self.corr.J, info


class ConstantJacobianSource:
    """A fixed Jacobian J (N*d, n_u) fitted offline; f0 = 0 (quasi-static)."""

    history_len = 2

    def __init__(self, J: np.ndarray) -> None:
        self.J = np.asarray(J, float)

    def reset(self) -> None:
        pass

    def probe(self, obs: Observation) -> np.ndarray | None:
        return None

    def linearize(self, obs: Observation, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        return self.J @ u_ref, self.J.copy(), {}


def fit_constant_jacobian(velocities: np.ndarray, controls: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
    """Least-squares J with Ẋ ≈ J·u over samples: velocities (S, N*d), controls (S, n_u) → J (N*d, n_u)."""
    U = np.asarray(controls, float)
    X = np.asarray(velocities, float)
    A = U.T @ U + ridge * np.eye(U.shape[1])
    return np.linalg.solve(A, U.T @ X).T

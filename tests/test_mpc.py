"""LinearizedMPC against independent truth: the closed-form batch least-squares optimum, the finite-horizon LQR
(Riccati recursion) optimum, and its constraints.

The two reference solutions below are written from the problem statement (dynamics rolled out into a dense prediction
matrix and solved by normal equations; or dynamic programming on the augmented state), sharing no code with the
CasADi/OSQP construction — and with each other.
"""

import numpy as np
import pytest

from coiler.core.config import load_named
from coiler.core.errors import ConfigError
from controllers.config import MPCConfig, OSQPSettings
from controllers.mpc import LinearizedMPC, MPCStatus

N, D, NU = 13, 2, 3
TIGHT = OSQPSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, time_limit_s=1.0)
WIDE = dict(twist_max=[100.0], accel_max=[1e4], workspace_min_m=[-50.0, -50.0], workspace_max_m=[50.0, 50.0], osqp=TIGHT)


def batch_least_squares(cfg: MPCConfig, X0, Xs, f0, J, u_ref, u_prev, w):
    """argmin_U Σ_k (X_k − X*)ᵀW_k(X_k − X*) + Σ uᵀRu + Σ ΔuᵀSΔu  for X_{k+1} = X_k + dt(f0 + J(u_k − u_ref)); dense normal equations."""
    H, dt = cfg.horizon, cfg.dt_s
    nx, nu = J.shape
    Wrow = np.repeat(w, nx // len(w))
    G = np.zeros((H * nx, H * nu))
    E0 = np.zeros(H * nx)
    Wb = np.zeros(H * nx)
    for k in range(1, H + 1):
        rows = slice((k - 1) * nx, k * nx)
        E0[rows] = X0 - Xs + k * dt * (f0 - J @ u_ref)
        Wb[rows] = Wrow * (cfg.terminal_weight if k == H else 1.0)
        for j in range(k):
            G[rows, j * nu : (j + 1) * nu] = dt * J
    R = np.tile(np.broadcast_to(cfg.effort_weight, nu), H)
    S = np.tile(np.broadcast_to(cfg.rate_weight, nu), H)
    Dm = np.eye(H * nu) - np.eye(H * nu, k=-nu)
    d0 = np.zeros(H * nu)
    d0[:nu] = u_prev
    Hm = G.T @ (Wb[:, None] * G) + np.diag(R) + Dm.T @ (S[:, None] * Dm)
    g = G.T @ (Wb * E0) - Dm.T @ (S * d0)
    U = np.linalg.solve(Hm, -g)
    E = E0 + G @ U
    DU = Dm @ U - d0
    cost = E @ (Wb * E) + U @ (R * U) + DU @ (S * DU)
    return U.reshape(H, nu), cost


def lqr_first_controls(cfg: MPCConfig, X0, Xs, f0, J, u_ref, u_prev, w):
    """The same problem by dynamic programming: a finite-horizon LQR (backward Riccati recursion) on the augmented state
    z = [X − X*; u(k−1); 1] with input u(k); returns the optimal control sequence rolled forward from z(0)."""
    H, dt = cfg.horizon, cfg.dt_s
    nx, nu = J.shape
    nz = nx + nu + 1
    c = dt * (f0 - J @ u_ref)
    A = np.zeros((nz, nz))
    A[:nx, :nx] = np.eye(nx)
    A[:nx, -1] = c
    A[-1, -1] = 1.0
    B = np.zeros((nz, nu))
    B[:nx] = dt * J
    B[nx : nx + nu] = np.eye(nu)
    Wrow = np.repeat(w, nx // len(w))
    R = np.diag(np.broadcast_to(cfg.effort_weight, nu))
    S = np.diag(np.broadcast_to(cfg.rate_weight, nu))
    E = np.zeros((nu, nz))
    E[:, nx : nx + nu] = -np.eye(nu)  # u − u_last = u + E z
    P = np.zeros((nz, nz))
    gains = []
    for k in reversed(range(H)):
        Wk = np.diag(Wrow * (cfg.terminal_weight if k == H - 1 else 1.0))
        # Stage cost: e(k+1)ᵀ W e(k+1) + uᵀRu + (u − u_last)ᵀS(u − u_last), e(k+1) = Ae z + Be u; plus V_{k+1}(Az + Bu).
        Ae, Be = A[:nx], B[:nx]
        Qzz = Ae.T @ Wk @ Ae + E.T @ S @ E + A.T @ P @ A
        Quu = Be.T @ Wk @ Be + R + S + B.T @ P @ B
        Quz = Be.T @ Wk @ Ae + S @ E + B.T @ P @ A
        K = -np.linalg.solve(Quu, Quz)
        P = Qzz + Quz.T @ K
        gains.append(K)
    gains.reverse()
    z = np.concatenate([X0 - Xs, u_prev, [1.0]])
    U = []
    for K in gains:
        u = K @ z
        U.append(u)
        z = A @ z + B @ u
    return np.array(U)


def fiber_problem(rng, spread=0.03):
    s = np.linspace(0, 1, N)
    X0 = np.column_stack([0.5 * s, 0.1 + 0.05 * np.sin(3 * s)])  # clip at the origin, fiber in y >= 0
    Xs = X0 + rng.normal(0, spread, (N, D)) * s[:, None]
    J = np.zeros((N * D, NU))
    for i in range(N):
        r = X0[i] - X0[-1]
        J[2 * i : 2 * i + 2, :2] = s[i] * np.eye(2)
        J[2 * i : 2 * i + 2, 2] = s[i] ** 2 * np.array([-r[1], r[0]])
    J *= 1 + rng.normal(0, 0.1, J.shape)
    return X0, Xs, J


@pytest.mark.parametrize("seed", range(6))
def test_unconstrained_equals_batch_least_squares(seed):
    rng = np.random.default_rng(seed)
    cfg = MPCConfig(horizon=int(rng.integers(3, 12)), terminal_weight=float(rng.uniform(0, 8)), **WIDE)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=100.0)
    X0, Xs, J = fiber_problem(rng)
    J = J + rng.normal(0, 0.3, J.shape)
    f0 = rng.normal(0, 0.01, N * D)
    u_ref, u_prev = rng.normal(0, 0.03, NU), rng.normal(0, 0.03, NU)
    w = rng.uniform(0.0, 3.0, N)
    sol = mpc.solve(X0, Xs, f0, J, u_ref, u_prev, keypoint_weights=w)
    U, cost = batch_least_squares(cfg, X0.ravel(), Xs.ravel(), f0, J, u_ref, u_prev, w)
    assert sol.status is MPCStatus.SOLVED
    np.testing.assert_allclose(sol.controls, U, atol=1e-6 * max(1.0, np.abs(U).max()))
    np.testing.assert_allclose(sol.twist, U[0], atol=1e-6)
    assert sol.cost == pytest.approx(cost, rel=1e-6, abs=1e-10)
    # The predicted states are the model's rollout of the plan.
    X = X0.ravel()
    for k in range(cfg.horizon):
        X = X + cfg.dt_s * (f0 + J @ (U[k] - u_ref))
    np.testing.assert_allclose(sol.predicted_states[-1].ravel(), X, atol=1e-7)
    np.testing.assert_allclose(sol.predicted_states[0], X0)
    # And by dynamic programming (finite-horizon LQR): the same optimum.
    np.testing.assert_allclose(lqr_first_controls(cfg, X0.ravel(), Xs.ravel(), f0, J, u_ref, u_prev, w), U, atol=1e-9 * max(1.0, np.abs(U).max()))


def test_shipped_config_solves_the_real_size():
    cfg = load_named(MPCConfig, "controllers", "mpc")
    cfg = cfg.model_copy(update={"osqp": cfg.osqp.model_copy(update={"time_limit_s": 0.0})})  # speed is `coiler bench mpc`
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6)
    X0, Xs, J = fiber_problem(np.random.default_rng(3))
    sol = mpc.solve(X0, Xs, J @ np.zeros(NU), J, np.zeros(NU), np.zeros(NU))
    assert sol.status is MPCStatus.SOLVED and sol.twist.shape == (NU,) and sol.predicted_states.shape == (cfg.horizon + 1, N, D)


def test_twist_and_rate_bounds_hold_when_active():
    cfg = MPCConfig(twist_max=[0.05, 0.04, 0.3], accel_max=[0.2, 0.2, 1.0], workspace_min_m=[-5, -5], workspace_max_m=[5, 5], osqp=TIGHT)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=100.0)
    X0, _, J = fiber_problem(np.random.default_rng(1))
    Xs = X0 + np.array([0.5, -0.5])  # far away: the unconstrained optimum is far beyond the bounds
    u_prev = np.array([0.01, -0.02, 0.0])
    sol = mpc.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), u_prev)
    assert sol.status is MPCStatus.SOLVED
    du = np.diff(np.vstack([u_prev, sol.controls]), axis=0)
    tol = 1e-7
    assert np.all(np.abs(sol.controls) <= np.array(cfg.twist_max) + tol)
    assert np.all(np.abs(du) <= np.array(cfg.accel_max) * cfg.dt_s + tol)
    # Active: the first step accelerates at the bound towards the target, the plan reaches the speed limits.
    np.testing.assert_allclose(sol.twist[:2], u_prev[:2] + np.array([1, -1]) * 0.2 * cfg.dt_s, atol=1e-6)
    assert np.abs(sol.controls[-1, 0]) == pytest.approx(0.05, abs=1e-6)
    assert np.abs(sol.controls[-1, 1]) == pytest.approx(0.04, abs=1e-6)
    # The applied twist always respects the bounds exactly (clipped), even though ADMM meets them only to eps.
    loose = LinearizedMPC(cfg.model_copy(update={"osqp": OSQPSettings(eps_abs=1e-3, eps_rel=1e-3)}), N, D, NU, 100.0)
    s2 = loose.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), u_prev)
    assert np.all(np.abs(s2.twist) <= np.array(cfg.twist_max)) and np.all(np.abs(s2.twist - u_prev) <= np.array(cfg.accel_max) * cfg.dt_s + 1e-15)


def _gripper_path(sol, cfg, p0):
    return p0 + cfg.dt_s * np.cumsum(sol.controls[:, :D], axis=0)


def test_overstretch_half_plane_holds_when_the_target_pulls_outward():
    L = 0.6
    cfg = MPCConfig(workspace_min_m=[-5, -5], workspace_max_m=[5, 5], overstretch_fraction=0.95, osqp=TIGHT)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=L)
    clip = np.array([0.0, 0.0])
    s = np.linspace(0, 1, N)
    X0 = np.column_stack([0.55 * s, np.zeros(N)])  # gripper 0.55 m from the clip, limit 0.57 m
    Xs = np.column_stack([0.75 * s, np.zeros(N)])  # the target would need 0.75 m
    J = np.kron(s[:, None], np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    sol = mpc.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), np.zeros(NU), clip_m=clip)
    assert sol.status is MPCStatus.SOLVED
    p = _gripper_path(sol, cfg, X0[-1])
    assert np.all(p[:, 0] <= 0.95 * L + 1e-6)
    assert p[:, 0].max() == pytest.approx(0.95 * L, abs=1e-5)  # active: it goes right up to the limit
    assert not sol.constraints_relaxed
    # Sideways the half-plane is the tangent of the circle: a direction off the x axis is still bounded along n.
    X1 = np.column_stack([0.55 * s * np.cos(0.5), 0.55 * s * np.sin(0.5)])
    Xs1 = X1 * 1.4
    sol1 = mpc.solve(X1, Xs1, np.zeros(N * D), J, np.zeros(NU), np.zeros(NU), clip_m=clip)
    n = X1[-1] / np.linalg.norm(X1[-1])
    assert np.all(_gripper_path(sol1, cfg, X1[-1]) @ n <= 0.95 * L + 1e-6)


def test_workspace_box_holds_and_starting_outside_steers_back():
    cfg = MPCConfig(workspace_min_m=[-0.3, -0.5], workspace_max_m=[0.3, -0.3], osqp=TIGHT)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=10.0)
    s = np.linspace(0, 1, N)
    X0 = np.column_stack([-0.3 + 0.55 * s, np.full(N, -0.36)])  # gripper at (0.25, -0.36)
    Xs = X0 + np.array([0.3, 0.3])  # target outside the box
    J = np.kron(s[:, None], np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    sol = mpc.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), np.zeros(NU))
    p = _gripper_path(sol, cfg, X0[-1])
    assert sol.status is MPCStatus.SOLVED and not sol.constraints_relaxed
    assert np.all(p <= np.array([0.3, -0.3]) + 1e-6) and np.all(p >= np.array([-0.3, -0.5]) - 1e-6)
    assert p[:, 0].max() == pytest.approx(0.3, abs=1e-5) and p[:, 1].max() == pytest.approx(-0.3, abs=1e-5)
    # Starting outside the box and moving further out: still solved (bounds relaxed to what braking can reach), the plan
    # brakes at the rate bound and heads back in at the speed bound.
    X_out = X0 + np.array([0.2, 0.0])
    u_out = np.array([0.05, 0.0, 0.0])
    sol = mpc.solve(X_out, X_out, J @ u_out, J, u_out, u_out)
    assert sol.status is MPCStatus.SOLVED and sol.constraints_relaxed
    du = np.array(cfg.accel_max[0]) * cfg.dt_s
    # (within the 0.1 mm margin a relaxed bound keeps beyond the reachable extreme: 1e-4 m / dt = 1e-3 m/s)
    np.testing.assert_allclose(sol.controls[:, 0], np.maximum(0.05 - du * np.arange(1, cfg.horizon + 1), -cfg.twist_max[0]), atol=1.1e-3)


def test_height_above_the_table_in_3d():
    cfg = MPCConfig(twist_max=[0.1, 0.1, 0.1, 0.5, 0.5, 0.5], accel_max=[1.0] * 6, effort_weight=[0.01] * 6, rate_weight=[0.1] * 6,
                    workspace_min_m=[-1, -1, -1], workspace_max_m=[1, 1, 1], min_height_m=0.02, osqp=TIGHT)  # fmt: skip
    mpc = LinearizedMPC(cfg, 5, 3, 6, fiber_length_m=10.0)
    s = np.linspace(0, 1, 5)
    X0 = np.column_stack([s * 0.3, np.zeros(5), np.full(5, 0.05)])
    Xs = X0 - np.array([0.0, 0.0, 0.2])  # below the table
    J = np.kron(s[:, None], np.hstack([np.eye(3), np.zeros((3, 3))]))
    sol = mpc.solve(X0, Xs, np.zeros(15), J, np.zeros(6), np.zeros(6))
    p = X0[-1] + cfg.dt_s * np.cumsum(sol.controls[:, :3], axis=0)
    assert sol.status is MPCStatus.SOLVED
    assert p[:, 2].min() == pytest.approx(0.02, abs=1e-5)


def test_warm_start_gives_the_same_solution():
    cfg = load_named(MPCConfig, "controllers", "mpc").model_copy(update={"osqp": TIGHT})
    rng = np.random.default_rng(5)
    problems = []
    for _ in range(4):
        X0, Xs, J = fiber_problem(rng, spread=0.08)
        problems.append((X0, Xs, rng.normal(0, 0.005, N * D), J, rng.normal(0, 0.02, NU), rng.normal(0, 0.02, NU)))
    warm = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6)
    warm_solutions = [warm.solve(*p) for p in problems + problems[::-1]]
    for i, p in enumerate(problems + problems[::-1]):
        cold = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6).solve(*p)
        assert warm_solutions[i].status is MPCStatus.SOLVED and cold.status is MPCStatus.SOLVED
        np.testing.assert_allclose(warm_solutions[i].controls, cold.controls, atol=1e-6)
    # Re-solving the problem just solved starts from its own solution: fewer iterations than a cold start.
    again = warm.solve(*problems[0])
    cold = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6).solve(*problems[0])
    assert again.iterations < cold.iterations


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda a: a.update(keypoints=np.full((N, D), np.nan)), "non-finite"),
        (lambda a: a.update(J=np.inf * np.ones((N * D, NU))), "non-finite"),
        (lambda a: a.update(J=np.ones((N * D, NU + 1))), "shape"),
        (lambda a: a.update(target=np.zeros((N - 1, D))), "shape"),
        (lambda a: a.update(u_ref=None), "shape"),
        (lambda a: a.update(keypoint_weights=-np.ones(N)), "negative"),
    ],
)
def test_invalid_input_gives_a_decelerating_twist(mutate, fragment):
    cfg = load_named(MPCConfig, "controllers", "mpc")
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6)
    X0, Xs, J = fiber_problem(np.random.default_rng(0))
    u_prev = np.array([0.08, -0.03, 0.02])
    args = dict(keypoints=X0, target=Xs, f0=np.zeros(N * D), J=J, u_ref=u_prev, u_prev=u_prev)
    mutate(args)
    sol = mpc.solve(**args)
    assert sol.status is MPCStatus.INVALID_INPUT and fragment in sol.message and not sol.ok
    du = np.array(cfg.accel_max) * cfg.dt_s
    np.testing.assert_allclose(sol.twist, np.sign(u_prev) * np.maximum(np.abs(u_prev) - du, 0))
    assert np.all(np.abs(sol.twist) <= np.abs(u_prev))


def test_nan_previous_twist_gives_zero():
    mpc = LinearizedMPC(MPCConfig(), N, D, NU, fiber_length_m=0.6)
    X0, Xs, J = fiber_problem(np.random.default_rng(0))
    sol = mpc.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), np.array([np.nan, 0, 0]))
    assert sol.status is MPCStatus.INVALID_INPUT and np.all(sol.twist == 0)


def test_iteration_cap_and_time_limit_give_safe_commands():
    X0, Xs, J = fiber_problem(np.random.default_rng(2), spread=0.1)
    u_prev = np.array([0.05, 0.05, 0.1])
    for osqp_cfg, status in ((OSQPSettings(max_iter=10, check_termination=1, eps_abs=1e-12, eps_rel=1e-12), MPCStatus.FAILED),
                             (OSQPSettings(time_limit_s=1e-7, eps_abs=1e-12, eps_rel=1e-12, max_iter=100000), MPCStatus.TIMEOUT)):  # fmt: skip
        cfg = MPCConfig(osqp=osqp_cfg)
        mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=0.6)
        sol = mpc.solve(X0, Xs, np.zeros(N * D), J, np.zeros(NU), u_prev)
        assert sol.status is status and not sol.ok
        np.testing.assert_allclose(sol.twist, np.sign(u_prev) * np.maximum(np.abs(u_prev) - np.array(cfg.accel_max) * cfg.dt_s, 0))
        assert np.isnan(sol.cost)


def test_inconsistent_sizes_are_config_errors():
    with pytest.raises(ConfigError, match="twist_max"):
        LinearizedMPC(MPCConfig(twist_max=[0.1, 0.1]), N, D, NU, 0.6)
    with pytest.raises(ConfigError, match="workspace_min_m"):
        LinearizedMPC(MPCConfig(), N, 3, 6, 0.6)
    with pytest.raises(ConfigError, match="fiber_length_m"):
        LinearizedMPC(MPCConfig(), N, D, NU, 0.0)


def test_closed_loop_with_motion_and_kinematics_reaches_a_reachable_target():
    """MPC → TwistMotion (500 Hz) → UR5 forward kinematics → a string-like fiber (keypoints on the clip–gripper segment).

    Checks the whole control chain and its frames without the simulator: the planar twist the MPC plans in the table
    frame moves the real TCP so that the keypoints reach a target made by the same plant.
    """
    from coiler.core.config import config_root, load
    from coiler.core.schemas import RobotConfig
    from coiler.core.types import JointState
    from controllers.motion import TwistMotion

    robot = load(RobotConfig, config_root() / "robot.yaml")
    motion = TwistMotion(robot)
    motion.reset(JointState(np.array(robot.home_rad), np.zeros(6), 0.0))
    kin = motion.kinematics
    s = np.linspace(0, 1, N)
    clip = np.array([0.0, 0.0])

    def layout(p):
        return clip + s[:, None] * (p - clip)

    p0 = kin.tcp_pose(np.array(robot.home_rad))[:2, 3]
    goal = p0 + np.array([0.06, 0.04])
    L = float(np.linalg.norm(goal - clip)) / 0.9
    cfg = load_named(MPCConfig, "controllers", "mpc")
    # no wall-time cap: this checks the control chain, and a loaded CI machine must not turn it into a timing test
    cfg = cfg.model_copy(update={"workspace_min_m": [-0.6, -0.1], "workspace_max_m": [0.6, 0.7],
                                 "osqp": cfg.osqp.model_copy(update={"time_limit_s": 0.0})})
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=L)
    J = np.kron(s[:, None], np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    u = np.zeros(NU)
    steps = round(robot.servo_hz * cfg.dt_s)
    errors = []
    for _ in range(40):
        p = kin.tcp_pose(motion.commanded_positions())[:2, 3]
        X = layout(p)
        errors.append(np.linalg.norm(X - layout(goal), axis=1).mean())
        sol = mpc.solve(X, layout(goal), J @ u, J, u, u, gripper_m=p, clip_m=clip)
        assert sol.ok
        u = sol.twist
        for _ in range(steps):
            motion.step(u)
    assert errors[0] > 0.03 and errors[-1] < 1e-3
    T = kin.tcp_pose(motion.commanded_positions())
    assert T[2, 2] < -0.999 and abs(T[2, 3] - motion.height_ref_m) < 1e-4  # tool still down, height held


@pytest.mark.parametrize(
    "body, fragment",
    [
        ("twist_max: [0.1, -0.1, 0.5]\n", "twist_max: every entry must be > 0"),
        ("horizon: 0\n", "field 'horizon'"),
        ("workspace_min_m: [0, 0]\nworkspace_max_m: [1, -1]\n", "workspace_max_m must be > workspace_min_m"),
        ("osqp:\n  polish: true\n", "unknown key 'osqp.polish'"),
        ("dt: 0.1\n", "unknown key 'dt'"),
    ],
)
def test_bad_mpc_config_files_are_one_line_errors(tmp_path, body, fragment):
    from coiler.core.config import load

    path = tmp_path / "mpc.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load(MPCConfig, path)
    assert str(path) in str(info.value) and fragment in str(info.value) and "\n" not in str(info.value)


def _yaw_plan(sol, cfg, p0, yaw0):
    p = _gripper_path(sol, cfg, p0)
    yaw = yaw0 + cfg.dt_s * np.cumsum(sol.controls[:, 2])
    return p, yaw - np.arctan2(p[:, 1], p[:, 0])  # clip at the origin


def test_yaw_deviation_bound_holds_and_is_inactive_without_a_yaw():
    cfg = MPCConfig(yaw_deviation_max_rad=2.0, workspace_min_m=[-5, -5], workspace_max_m=[5, 5], osqp=TIGHT)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=10.0)
    s = np.linspace(0, 1, N)
    X0 = np.column_stack([0.4 * s, np.zeros(N)])  # chord along +x
    J = np.zeros((N * D, NU))
    J[1::2, 2] = 0.05 * s  # rotating the gripper swings the keypoints in y
    Xs = X0.copy()
    Xs[:, 1] += 0.05 * s  # ... and the target wants ~1 rad more rotation
    args = (X0, Xs, np.zeros(N * D), J, np.zeros(NU), np.zeros(NU))
    free = mpc.solve(*args)
    assert cfg.dt_s * free.controls[:, 2].sum() > 0.5  # unbounded, it would turn ~1 rad
    sol = mpc.solve(*args, gripper_yaw_rad=1.9)
    assert sol.status is MPCStatus.SOLVED and not sol.constraints_relaxed
    p, dev = _yaw_plan(sol, cfg, X0[-1], 1.9)
    r0 = X0[-1]
    dev_lin = 1.9 + cfg.dt_s * np.cumsum(sol.controls[:, 2]) - (p - r0) @ (np.array([-r0[1], r0[0]]) / (r0 @ r0))
    assert dev_lin.max() <= 2.0 + 1e-6 and dev_lin.max() == pytest.approx(2.0, abs=1e-5)  # the QP's rows: held, active
    assert dev.max() <= 2.0 + 5e-3  # the true chord: the linearisation is second order in the gripper motion
    # Already beyond the bound and turning further: still solved, the yaw rate brakes at its rate bound.
    w0 = 0.3
    past = mpc.solve(X0, Xs, J[:, 2] * w0, J, np.array([0, 0, w0]), np.array([0, 0, w0]), gripper_yaw_rad=2.3)
    assert past.status is MPCStatus.SOLVED and past.constraints_relaxed
    np.testing.assert_allclose(past.controls[:3, 2], w0 - np.array(cfg.accel_max[2]) * cfg.dt_s * np.arange(1, 4), atol=2e-2)


def test_keepout_disk_around_the_robot_base_holds_and_is_inactive_when_not_given():
    cfg = MPCConfig(workspace_min_m=[-5, -5], workspace_max_m=[5, 5], overstretch_fraction=1.0, osqp=TIGHT)
    mpc = LinearizedMPC(cfg, N, D, NU, fiber_length_m=2.0)
    s = np.linspace(0, 1, N)
    base = np.array([0.1, 0.85])
    X0 = np.column_stack([0.2 * s, 0.5 * s])  # gripper at (0.2, 0.5): 0.364 m from the base
    Xs = np.column_stack([0.15 * s, 0.75 * s])  # the target would put it 0.112 m from the base
    J = np.kron(s[:, None], np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    args = (X0, Xs, np.zeros(N * D), J, np.zeros(NU), np.zeros(NU))
    sol = mpc.solve(*args, clip_m=np.zeros(2), keepout_center_m=base, keepout_radius_m=0.30)
    assert sol.status is MPCStatus.SOLVED and not sol.constraints_relaxed
    m = (X0[-1] - base) / np.linalg.norm(X0[-1] - base)
    proj = (_gripper_path(sol, cfg, X0[-1]) - base) @ m
    assert np.all(proj >= 0.30 - 1e-6) and proj.min() == pytest.approx(0.30, abs=1e-4)  # active, and it holds
    free = mpc.solve(*args, clip_m=np.zeros(2))
    assert ((_gripper_path(free, cfg, X0[-1]) - base) @ m).min() < 0.29  # without the disk the plan goes inside

"""The MPC with the two-arm layout (n_u = 12) against independent truth: with its constraints inactive it is the batch least-squares and the
finite-horizon LQR optimum (the planar MPC's reference solutions, tests/test_mpc.py); every active bound holds on the
plan (and, re-linearised tick by tick, on the true nonlinear quantities); an unreachable start is relaxed, not
infeasible; bad input and solver failure give the safe decelerating twist."""

import math

import numpy as np
import pytest
from test_mpc import TIGHT, batch_least_squares, lqr_first_controls

from coiler.core.config import load_named
from coiler.core.errors import ConfigError
from coiler.core.geometry import rotation_log
from controllers.config import MPCConfig, OSQPSettings
from controllers.layout import ANGULAR, LINEAR, ControlLayout
from controllers.mpc import LinearizedMPC, MPCStatus

N, NU = 13, 12
TWO_ARMS = ControlLayout.uniform(LINEAR + ANGULAR, 2)
#: the two-arm settings' defaults (the shipped ones are configs/controllers/mpc_dual.yaml)
DUAL_DEFAULTS = dict(effort_weight=[0.02, 0.02, 0.02, 0.002, 0.002, 0.002], rate_weight=[0.2, 0.2, 0.2, 0.02, 0.02, 0.02],
                     twist_max=[0.08, 0.08, 0.08, 0.6, 0.6, 0.6], accel_max=[0.4, 0.4, 0.4, 3.0, 3.0, 3.0],
                     workspace_min_m=[[-0.55, -0.20, 0.0], [-0.55, -0.20, 0.0]], workspace_max_m=[[0.55, 0.80, 0.70], [0.55, 0.80, 0.70]],
                     min_height_m=0.02, min_distance_m=0.10, cone_half_angle_rad=0.8, arm_separation_m=0.02, formulation="sums")


def DualMPCConfig(**fields) -> MPCConfig:
    """An MPC config for two arms: `DUAL_DEFAULTS`, with ``fields`` over them."""
    return MPCConfig(**{**DUAL_DEFAULTS, **fields})


class DualArmMPC(LinearizedMPC):
    """The MPC with the two-arm layout, called as the loop's shape controller calls it (the arms' poses and bases)."""

    def __init__(self, config, n_keypoints, fiber_length_m, workspace_min_m=None, workspace_max_m=None):
        super().__init__(config, n_keypoints, 3, NU, fiber_length_m, TWO_ARMS, workspace_min_m, workspace_max_m)

    def solve(self, keypoints, target, f0, J, u_ref, u_prev, grippers_m, tool_axes, start_axes, base_positions_m, keypoint_weights=None):
        return super().solve(keypoints, target, f0, J, u_ref, u_prev, keypoint_weights, gripper_m=grippers_m,
                             keepout_center_m=base_positions_m, keepout_radius_m=self.config.base_keepout_radius_m,
                             tool_axes=tool_axes, start_axes=start_axes)
BASES = np.array([[-0.60, 0.30, 0.0], [0.60, 0.30, 0.0]])
DOWN = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
GRIP = np.array([[-0.20, 0.30, 0.40], [0.20, 0.30, 0.40]])
WIDE = dict(twist_max=[100.0], accel_max=[1e4], workspace_min_m=[[-50.0] * 3] * 2, workspace_max_m=[[50.0] * 3] * 2,
            min_height_m=0.0, overstretch_fraction=1.0, min_distance_m=0.0, cone_half_angle_rad=3.0,
            base_keepout_radius_m=0.0, arm_separation_m=-1.0, osqp=TIGHT)


def hanging(grip=GRIP, sag=0.15):
    """(N, 3) keypoints of a fiber hanging between the grippers (arm 0's first)."""
    s = np.linspace(0, 1, N)[:, None]
    X = (1 - s) * grip[0] + s * grip[1]
    X[:, 2] -= sag * 4 * s[:, 0] * (1 - s[:, 0])
    return X


def kinematic_jacobian(X, grip=GRIP):
    """(3N, 12): keypoint i follows arm 0's tool rigidly with weight 1 − s_i and arm 1's with s_i."""
    s = np.linspace(0, 1, N)
    J = np.zeros((3 * N, NU))
    for i in range(N):
        for a, wa in ((0, 1 - s[i]), (1, s[i])):
            r = X[i] - grip[a]
            J[3 * i : 3 * i + 3, 6 * a : 6 * a + 3] = wa * np.eye(3)
            J[3 * i : 3 * i + 3, 6 * a + 3 : 6 * a + 6] = -wa * np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return J


def solve(mpc, X0, Xs, J, u_prev=None, grip=GRIP, axes=DOWN, start=DOWN, f0=None, **kw):
    f0 = np.zeros(3 * N) if f0 is None else f0
    u_prev = np.zeros(NU) if u_prev is None else u_prev
    return mpc.solve(X0, Xs, f0, J, np.zeros(NU), u_prev, grip, axes, start, BASES, **kw)


def paths(sol, dt, grip=GRIP):
    """Planned TCP positions (H, 2, 3) and tool rotation vectors (H, 2, 3) relative to now."""
    U = sol.controls.reshape(-1, 2, 6)
    return grip + dt * np.cumsum(U[:, :, :3], axis=0), dt * np.cumsum(U[:, :, 3:], axis=0)


@pytest.mark.parametrize("seed", range(4))
def test_inactive_constraints_give_the_least_squares_and_lqr_optimum(seed):
    rng = np.random.default_rng(seed)
    weights = {k: rng.uniform(0.001, 0.3, NU).tolist() for k in ("effort_weight", "rate_weight")}
    cfg = DualMPCConfig(horizon=int(rng.integers(3, 10)), terminal_weight=float(rng.uniform(0, 8)), **weights, **WIDE)
    mpc = DualArmMPC(cfg, N, fiber_length_m=100.0)
    X0 = hanging()
    Xs = X0 + rng.normal(0, 0.02, X0.shape)
    J = kinematic_jacobian(X0) + rng.normal(0, 0.2, (3 * N, NU))
    f0 = rng.normal(0, 0.01, 3 * N)
    u_ref, u_prev = rng.normal(0, 0.03, NU), rng.normal(0, 0.03, NU)
    w = rng.uniform(0.0, 3.0, N)
    sol = mpc.solve(X0, Xs, f0, J, u_ref, u_prev, GRIP, DOWN, DOWN, BASES, keypoint_weights=w)
    U, cost = batch_least_squares(cfg, X0.ravel(), Xs.ravel(), f0, J, u_ref, u_prev, w)
    assert sol.status is MPCStatus.SOLVED and not sol.constraints_relaxed
    np.testing.assert_allclose(sol.controls, U, atol=1e-6 * max(1.0, np.abs(U).max()))
    assert sol.cost == pytest.approx(cost, rel=1e-6, abs=1e-10)
    np.testing.assert_allclose(lqr_first_controls(cfg, X0.ravel(), Xs.ravel(), f0, J, u_ref, u_prev, w), U,
                               atol=1e-9 * max(1.0, np.abs(U).max()))
    X = X0.ravel() + cfg.dt_s * np.cumsum(f0 + (U - u_ref) @ J.T, axis=0)[-1]
    np.testing.assert_allclose(sol.predicted_states[-1].ravel(), X, atol=1e-7)


def test_six_per_component_values_are_used_for_both_arms():
    six = dict(effort_weight=[0.01, 0.02, 0.03, 0.001, 0.002, 0.003], rate_weight=[0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    wide = {k: v for k, v in WIDE.items()}
    a = DualArmMPC(DualMPCConfig(**six, **wide), N, 100.0)
    b = DualArmMPC(DualMPCConfig(**{k: v * 2 for k, v in six.items()}, **wide), N, 100.0)
    np.testing.assert_array_equal(a.R, b.R)
    np.testing.assert_array_equal(a.R[:6], six["effort_weight"])
    with pytest.raises(ValueError, match="effort_weight"):
        DualArmMPC(DualMPCConfig(effort_weight=[0.1, 0.2]), N, 100.0)


def test_shipped_config_solves_the_real_size():
    cfg = load_named(MPCConfig, "controllers", "mpc_dual")
    cfg = cfg.model_copy(update={"osqp": cfg.osqp.model_copy(update={"time_limit_s": 0.0})})
    mpc = DualArmMPC(cfg, N, fiber_length_m=0.6)
    X0 = hanging()
    sol = solve(mpc, X0, X0 + np.array([0.0, 0.03, 0.02]), kinematic_jacobian(X0))
    assert sol.status is MPCStatus.SOLVED and sol.twist.shape == (NU,) and sol.predicted_states.shape == (cfg.horizon + 1, N, 3)


def test_twist_and_rate_bounds_hold_when_active():
    cfg = DualMPCConfig(**{**WIDE, "twist_max": [0.05, 0.04, 0.03, 0.3, 0.2, 0.1], "accel_max": [0.2, 0.2, 0.2, 1.0, 1.0, 1.0]})
    mpc = DualArmMPC(cfg, N, 100.0)
    X0 = hanging()
    J = kinematic_jacobian(X0)
    u_prev = np.r_[0.01, -0.02, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0]
    sol = solve(mpc, X0, X0 + np.array([0.5, -0.5, 0.3]), J, u_prev)
    assert sol.status is MPCStatus.SOLVED
    du = np.diff(np.vstack([u_prev, sol.controls]), axis=0)
    assert np.all(np.abs(sol.controls) <= mpc.u_max + 1e-7)
    assert np.all(np.abs(du) <= mpc.du_max + 1e-7)
    assert np.isclose(np.abs(sol.controls[-1, [0, 6]]), 0.05, atol=1e-6).all()  # the plan reaches the speed limit in x


def test_workspace_boxes_and_the_table_hold_when_the_target_is_outside():
    cfg = DualMPCConfig(**{**WIDE, "workspace_min_m": [[-0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]],
                           "workspace_max_m": [[0.5, 0.5, 0.45], [0.5, 0.5, 0.45]], "min_height_m": 0.35})
    mpc = DualArmMPC(cfg, N, 100.0)
    X0 = hanging()
    J = kinematic_jacobian(X0)
    for shift in ([0.0, 0.0, -0.3], [0.0, 0.0, 0.3], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0]):
        sol = solve(mpc, X0, X0 + np.array(shift), J)
        assert sol.status is MPCStatus.SOLVED
        p, _ = paths(sol, cfg.dt_s)
        assert np.all(p >= mpc.ws_lo - 1e-6) and np.all(p <= mpc.ws_hi + 1e-6)
        axis = int(np.flatnonzero(shift)[0])
        bound = mpc.ws_lo if shift[axis] < 0 else mpc.ws_hi
        assert np.isclose(p[-1, :, axis], bound[:, axis], atol=1e-4).all()  # active
    assert mpc.ws_lo[0, 2] == 0.35  # min_height_m raised the z lower bound


def test_gripper_distance_bounds_hold_and_are_active():
    L = 0.5
    cfg = DualMPCConfig(**{**WIDE, "overstretch_fraction": 0.97, "min_distance_m": 0.30})
    mpc = DualArmMPC(cfg, N, fiber_length_m=L)
    X0 = hanging()
    J = kinematic_jacobian(X0)
    s = np.linspace(0, 1, N)[:, None]
    for span, bound in ((0.9, 0.97 * L), (0.1, 0.30)):  # the target pulls the grippers apart / together along x
        Xs = X0.copy()
        Xs[:, 0] = (s[:, 0] - 0.5) * span
        sol = solve(mpc, X0, Xs, J)
        p, _ = paths(sol, cfg.dt_s)
        chord = (p[:, 1] - p[:, 0]) @ np.array([1.0, 0.0, 0.0])
        assert sol.status is MPCStatus.SOLVED
        assert np.all(chord <= 0.97 * L + 1e-6) and np.all(chord >= 0.30 - 1e-6)
        assert chord[-1] == pytest.approx(bound, abs=1e-4)


def _rotate(axis_angle):
    th = np.linalg.norm(axis_angle)
    if th < 1e-15:
        return np.eye(3)
    k = axis_angle / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def test_tool_cone_holds_on_the_true_rotation_when_relinearised_each_tick():
    """The target asks for a 1.2 rad tilt of both tools; the cone (0.5 rad) binds, and applying the plan's first twist
    tick by tick (exact rotation, kinematic plant) keeps each true tool axis within the cone."""
    alpha = 0.5
    cfg = DualMPCConfig(**{**WIDE, "cone_half_angle_rad": alpha, "twist_max": [0.08, 0.08, 0.08, 0.6, 0.6, 0.6],
                           "accel_max": [0.4, 0.4, 0.4, 3.0, 3.0, 3.0]})
    mpc = DualArmMPC(cfg, N, 100.0)
    X = hanging()
    grip = GRIP.copy()
    # Target: the keypoints rigidly rotated by 1.2 rad about the x axis through the chord (a twist of the held fiber).
    R_t = _rotate(np.array([1.2, 0.0, 0.0]))
    centre = grip.mean(axis=0)
    Xs = (X - centre) @ R_t.T + centre
    Rs = [np.diag([1.0, -1.0, -1.0])] * 2  # tool down
    u = np.zeros(NU)
    worst = 0.0
    for _ in range(60):
        axes = np.array([R[:, 2] for R in Rs])
        sol = solve(mpc, X, Xs, kinematic_jacobian(X, grip), u, grip=grip, axes=axes)
        assert sol.ok
        u = sol.twist
        X = X + cfg.dt_s * (kinematic_jacobian(X, grip) @ u).reshape(N, 3)
        for a in range(2):
            grip[a] = grip[a] + cfg.dt_s * u[6 * a : 6 * a + 3]
            Rs[a] = _rotate(cfg.dt_s * u[6 * a + 3 : 6 * a + 6]) @ Rs[a]
            worst = max(worst, math.acos(np.clip(Rs[a][:, 2] @ DOWN[a], -1, 1)))
    assert worst <= alpha + 2e-3  # linearisation error over one tick only
    assert worst >= alpha - 0.02  # and it was active (the target alone would tilt 1.2 rad)
    # The plan itself satisfies the linearised cone exactly.
    _, th = paths(sol, cfg.dt_s, grip)
    for a in range(2):
        z0 = Rs[a][:, 2]
        lin = DOWN[a] @ z0 + th[:, a] @ np.cross(z0, DOWN[a])
        assert np.all(lin >= math.cos(alpha) - 1e-6)
    assert np.linalg.norm(rotation_log(Rs[0])) > 0  # (the tools did rotate)


def test_base_keepout_and_arm_separation_hold_when_the_target_crosses_them():
    cfg = DualMPCConfig(**{**WIDE, "base_keepout_radius_m": 0.30, "arm_separation_m": 0.05})
    mpc = DualArmMPC(cfg, N, 100.0)
    X0 = hanging()
    J = kinematic_jacobian(X0)
    # (a) towards the own bases: arm 0 to (−0.55, 0.3), arm 1 to (0.55, 0.3)
    s = np.linspace(0, 1, N)[:, None]
    Xs = X0 + np.array([[-0.4, 0.0, -0.2]]) * (1 - s) + np.array([[0.4, 0.0, -0.2]]) * s
    sol = solve(mpc, X0, Xs, J)
    p, _ = paths(sol, cfg.dt_s)
    assert sol.status is MPCStatus.SOLVED
    for a in range(2):
        d_own = np.linalg.norm((p[:, a] - BASES[a])[:, :2], axis=1)
        assert np.all(d_own >= 0.30 - 1e-6) and d_own[-1] == pytest.approx(0.30, abs=1e-3)
    # (b) crossing over: arm 0 to +x, arm 1 to −x (the target swaps the fiber's ends)
    Xs = X0[::-1].copy()
    sol = solve(mpc, X0, Xs, J)
    p, _ = paths(sol, cfg.dt_s)
    assert sol.status is MPCStatus.SOLVED
    assert np.all(p[:, 0, 0] <= -0.05 + 1e-6) and np.all(p[:, 1, 0] >= 0.05 - 1e-6)
    assert p[-1, 0, 0] == pytest.approx(-0.05, abs=1e-3) and p[-1, 1, 0] == pytest.approx(0.05, abs=1e-3)


@pytest.mark.parametrize("case", ["below_table", "overstretched", "inside_keepout", "outside_cone", "crossed"])
def test_an_unreachable_start_is_relaxed_and_still_solved(case):
    cfg = load_named(MPCConfig, "controllers", "mpc_dual").model_copy(update={"osqp": TIGHT})
    L = 0.6
    mpc = DualArmMPC(cfg, N, fiber_length_m=L)
    grip, axes = GRIP.copy(), DOWN.copy()
    if case == "below_table":
        grip[:, 2] = 0.0
    elif case == "overstretched":
        grip[:, 0] = [-0.31, 0.31]  # 0.62 m > 0.97 L
    elif case == "inside_keepout":
        grip[0] = [-0.45, 0.30, 0.40]  # 0.15 m from base 0's axis
    elif case == "outside_cone":
        axes[0] = [math.sin(1.2), 0.0, -math.cos(1.2)]
    elif case == "crossed":
        grip[0, 0] = 0.01
        grip[1, 0] = 0.30
    X0 = hanging(grip)
    sol = solve(mpc, X0, X0, kinematic_jacobian(X0, grip), grip=grip, axes=axes)
    assert sol.status is MPCStatus.SOLVED and sol.constraints_relaxed
    p, th = paths(sol, cfg.dt_s, grip)
    if case == "below_table":
        # climbing at the rate bound: vz = 0.04, 0.08 m/s (accel 0.4 m/s², dt 0.1 s) → z = 4, 12 mm
        np.testing.assert_allclose(p[:2, :, 2], [[0.004] * 2, [0.012] * 2], atol=1e-6)
        assert np.all(p[-1, :, 2] >= cfg.min_height_m - 1e-6)
    elif case == "overstretched":
        assert p[-1, 1, 0] - p[-1, 0, 0] < 0.62
    elif case == "inside_keepout":
        assert np.linalg.norm(p[-1, 0, :2] - BASES[0, :2]) > 0.15
    elif case == "outside_cone":
        z = _rotate(th[-1, 0]) @ axes[0]
        assert z @ DOWN[0] > math.cos(1.2)
    elif case == "crossed":
        assert p[-1, 0, 0] < 0.01
    # the same start in the unrelaxed geometry is not relaxed
    ok = solve(mpc, hanging(), hanging(), kinematic_jacobian(hanging()))
    assert ok.status is MPCStatus.SOLVED and not ok.constraints_relaxed


def test_bad_input_and_solver_failure_give_the_safe_decelerating_twist():
    cfg = load_named(MPCConfig, "controllers", "mpc_dual")
    mpc = DualArmMPC(cfg, N, 0.6)
    X0 = hanging()
    J = kinematic_jacobian(X0)
    u_prev = np.tile([0.05, -0.05, 0.02, 0.4, 0.0, -0.4], 2)
    safe = np.sign(u_prev) * np.maximum(np.abs(u_prev) - mpc.du_max, 0.0)
    for kwargs in (dict(J=J[:, :6]), dict(J=np.full_like(J, np.nan)), dict(grip=GRIP[:1]), dict(axes=np.full((2, 3), np.inf))):
        sol = solve(mpc, X0, X0, **{"J": J, **kwargs}, u_prev=u_prev)
        assert sol.status is MPCStatus.INVALID_INPUT and not sol.ok
        np.testing.assert_allclose(sol.twist, safe)
    fail = DualArmMPC(cfg.model_copy(update={"osqp": OSQPSettings(max_iter=10, check_termination=1, eps_abs=1e-12, eps_rel=1e-12)}), N, 0.6)
    sol = solve(fail, X0, X0 + 0.05, J, u_prev)
    assert sol.status is MPCStatus.FAILED and np.isnan(sol.cost)
    np.testing.assert_allclose(sol.twist, safe)
    np.testing.assert_allclose(sol.controls, np.tile(safe, (cfg.horizon, 1)))


def test_inconsistent_sizes_are_config_errors():
    with pytest.raises(ConfigError, match="workspace"):
        DualArmMPC(DualMPCConfig(), N, 0.6, workspace_min_m=np.zeros((1, 3)))
    with pytest.raises(ConfigError, match="fiber_length_m"):
        DualArmMPC(DualMPCConfig(), N, 0.0)
    with pytest.raises(ConfigError, match="min_height_m"):
        DualArmMPC(DualMPCConfig(min_height_m=0.9), N, 0.6)


# --- the sums formulation and the shipped OSQP settings against the former solver, on recorded problems ----------
# coiler/bench/dual_qp_problems.npz: ticks of table1_* trials (pignn, pure_physical, fkm; `coiler bench mpc --cell dual
# --record`) with ``reference_controls``, the plans of the former solver (condensed QP, former OSQP settings) on them.
PLAN_TOL = 3e-4  # m/s, rad/s: the former solver's plans are within 2e-4 of the exact optimum on these problems


@pytest.fixture(scope="module")
def recorded():
    from coiler import qp_problems

    return qp_problems.load_problems(qp_problems.SHIPPED_PROBLEMS)


def _config(**update):
    """The shipped two-arm solver at the cost weights the shipped reference plans were computed with."""
    from coiler import qp_problems

    return load_named(MPCConfig, "controllers", "mpc_dual").model_copy(update={**qp_problems.SHIPPED_REFERENCE_WEIGHTS, **update})


def test_shipped_solver_reproduces_the_former_plans_on_recorded_problems(recorded):
    """The shipped QP (sums, OSQP scaling 1 / rho 0.3 / interval 10) replayed in trial order gives the former solver's
    plans to solver tolerance, every problem solved; and both are as close to the exact optimum (eps 1e-10)."""
    from coiler import qp_problems

    cfg = _config(osqp=_config().osqp.model_copy(update={"time_limit_s": 0.0}))
    exact_cfg = _config(formulation="condensed", osqp=TIGHT)
    new, exact = qp_problems.replay(recorded, [cfg, exact_cfg])
    assert cfg.formulation == "sums" and len(recorded["trial"]) >= 50
    assert set(new["status"].tolist()) == {"solved"}
    ref = recorded["reference_controls"]
    assert np.abs(new["controls"] - ref).max() < PLAN_TOL
    err_new = np.abs(new["controls"] - exact["controls"]).max()
    err_former = np.abs(ref - exact["controls"]).max()
    assert err_new < PLAN_TOL and err_former < PLAN_TOL


def test_sums_and_condensed_have_the_same_optimum(recorded):
    """The reformulation is exact: at tight tolerance both forms give the same plans (to 1e-6) and costs."""
    from coiler import qp_problems

    sub = {k: v[:12] for k, v in recorded.items()}
    sums, condensed = qp_problems.replay(sub, [_config(formulation="sums", osqp=TIGHT), _config(formulation="condensed", osqp=TIGHT)])
    assert np.abs(sums["controls"] - condensed["controls"]).max() < 1e-6
    assert np.abs(sums["controls"]).max() > 1e-3  # not trivially zero plans



def test_bench_mpc_dual_reports_both_solvers_as_json(capsys):
    """`coiler bench mpc --cell dual --json`: one JSON line with unit-named figures of the shipped and former solvers on
    the shipped recorded problems, the plans within solver tolerance of each other, every solve solved."""
    import json

    from coiler.cli import main

    assert main(["bench", "mpc", "--cell", "dual", "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("solve_ms_p50", "solve_ms_p99", "solve_cpu_ms_p99", "former_solve_ms_p50", "former_solve_ms_p99", "iterations_p99"):
        assert out[key] > 0, key
    assert out["statuses"] == {"solved": out["problems"]} and out["former_statuses"] == {"solved": out["problems"]}
    assert out["plan_max_abs_diff_vs_former"] < PLAN_TOL and out["plan_max_abs_diff_vs_reference"] < PLAN_TOL
    assert out["formulation"] == "sums" and out["qp_variables"] == 120


# --- the shipped angular weighting: a rotation the model believes weak is not starved -------------------------------
def test_the_rate_weighting_rotates_the_tools_all_the_way_to_a_target_that_needs_rotation():
    """A known linear plant X' = J u whose rotation columns are weak (rms 1 cm per rad on each keypoint coordinate, as
    the learned models' are) and orthogonal to every translation column; the target is the keypoints after rolling the
    tools +0.7 / −0.7 rad about x, so its only exact solution is that rotation (and no net translation). The closed loop
    with the rate weighting (no angular effort weight, the plan ending at rest: end_twist_weight 0.05 on ω) turns the
    tools all the way there within 15 s; with the former angular effort weight (0.02, no end term, what
    configs/controllers/mpc_dual.yaml ships) it is still short by more than 0.2 rad then."""
    shipped = load_named(MPCConfig, "controllers", "mpc_dual")
    shipped = shipped.model_copy(update={"osqp": shipped.osqp.model_copy(update={"time_limit_s": 0.0})})
    cfg = shipped.model_copy(update={"effort_weight": [0.02] * 3 + [0.0] * 3, "end_twist_weight": [0.0] * 3 + [0.05] * 3})
    X0 = hanging()
    K = kinematic_jacobian(X0)
    lin, ang = [0, 1, 2, 6, 7, 8], [3, 4, 5, 9, 10, 11]
    Q, _ = np.linalg.qr(K[:, lin])
    A = K[:, ang] - Q @ (Q.T @ K[:, ang])  # rotation columns orthogonal to the translation ones
    A *= 0.01 * math.sqrt(3 * N) / np.linalg.norm(A, axis=0).mean()
    J = K.copy()
    J[:, ang] = A
    theta = np.zeros(NU)
    theta[3], theta[9] = 0.7, -0.7
    Xs = X0 + (J @ theta).reshape(N, 3)

    def closed_loop(config, ticks=150):
        mpc = DualArmMPC(config, N, 0.6)
        X, u, moved = X0.copy(), np.zeros(NU), np.zeros(NU)
        for _ in range(ticks):
            sol = solve(mpc, X, Xs, J, u)
            assert sol.status is MPCStatus.SOLVED
            u = sol.twist
            X, moved = X + cfg.dt_s * (J @ u).reshape(N, 3), moved + cfg.dt_s * u
        return X, moved

    X, moved = closed_loop(cfg)
    np.testing.assert_allclose(moved[ang], theta[ang], atol=0.02)
    np.testing.assert_allclose(moved[lin], 0.0, atol=2e-3)
    assert np.linalg.norm(X - Xs, axis=1).mean() < 2e-4
    former = cfg.model_copy(update={"effort_weight": [0.02] * 6, "end_twist_weight": [0.0]})
    _, moved = closed_loop(former)
    assert np.all(np.abs(moved[[3, 9]]) < 0.7 - 0.2)

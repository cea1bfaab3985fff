"""The planar cell's pure-physical predictor (the 3D rod on the table) against analytic references, its contract, the
registry entries of pure_physical / rod_physical, and the online-learning settings (tuned file, probe order)."""

import dataclasses
import shutil

import numpy as np
import pytest

from coiler import controller_registry as reg
from coiler.core.config import config_root, load, load_named
from coiler.core.errors import ConfigError
from coiler.core.interfaces import Predictor
from coiler.core.schemas import FiberConfig
from coiler.core.types import n_controls
from coiler.tasks import load_task
from coiler.trial import load_mpc_config
from controllers.config import OnlineLearningConfig
from controllers.jacobian_sources import OnlineJacobianSource
from controllers.planar_physical import GripperYawSource, PlanarPhysicalConfig, PlanarPhysicalPredictor
from controllers.rod3d import Rod3DParams


@pytest.fixture(scope="module")
def fiber():
    return load_named(FiberConfig, "fibers", "fiber_0p6")


def _straight(L=0.6, n=13):
    return np.c_[np.linspace(0.0, L, n), np.zeros(n)]


def _arc(k=2.5, L=0.6):
    s = np.linspace(0, L, 13)
    return np.c_[np.sin(k * s) / k, (1 - np.cos(k * s)) / k]


def test_straight_fiber_under_axial_pull_stays_straight_and_stretches_uniformly(fiber):
    """A pure axial pull of a straight fiber clamped along +x: no lateral motion; the fiber is inextensible to within
    the EA springs, and the stretch it has is uniform (tension ≫ friction), so marker i moves by s_i/L of the end."""
    p = PlanarPhysicalPredictor(fiber)
    vx = 0.02
    v = p.predict(_straight()[None], np.array([vx, 0.0, 0.0]), gripper_yaw_rad=0.0)
    assert np.abs(v[:, 1]).max() < 1e-9 * vx
    np.testing.assert_allclose(v[-1], [vx, 0.0], atol=1e-12)
    assert abs(v[0, 0]) < 1e-12
    s = np.linspace(0.0, 1.0, 13)
    np.testing.assert_allclose(v[:, 0], s * vx, atol=0.02 * vx)
    # a taut fiber cannot follow a pull but by stretching (the 2 mm are a strain of 3e-3): the tension that takes,
    # EA·strain, exceeds the whole fiber's friction μ m g by > 1e3, which is why the stretch is uniform
    EA = fiber.youngs_modulus_pa * fiber.area_m2
    assert EA * vx * p.dt_s / fiber.length_m > 1e3 * fiber.friction * fiber.mass_per_length_kg_m * fiber.length_m * 9.81


@pytest.mark.parametrize("theta", [1e-4, -2e-4])
def test_small_gripper_yaw_bends_a_straight_fiber_like_a_clamped_clamped_beam(fiber, theta):
    """No friction: the end rotated by θ with its position held, the clip clamped: w(x) = θL(ξ³ − ξ²), ξ = x/L.

    "Small" is EA θ² L² / EI ≪ 1 (here ≤ 0.25): beyond it the length the bending needs between the two held ends
    stretches the fiber and its tension stiffens it (at θ = 0.01 the deflection is 0.73 of the linear beam's)."""
    params = dataclasses.replace(Rod3DParams.from_config(fiber), friction=0.0)
    p = PlanarPhysicalPredictor(fiber, params=params, sub=3, substeps=6)
    v = p.predict(_straight()[None], np.array([0.0, 0.0, theta / p.dt_s]), gripper_yaw_rad=0.0)
    w = v[:, 1] * p.dt_s
    xi = np.linspace(0.0, 1.0, 13)
    ref = theta * fiber.length_m * (xi**3 - xi**2)
    assert np.abs(ref).max() == pytest.approx(4.0 / 27.0 * abs(theta) * fiber.length_m, rel=0.02)
    EA = fiber.youngs_modulus_pa * fiber.area_m2
    assert EA * theta**2 * fiber.length_m**2 / fiber.bending_stiffness_nm2 < 0.25
    np.testing.assert_allclose(w, ref, atol=0.005 * np.abs(ref).max())
    assert np.abs(v[:, 0] * p.dt_s).max() < 0.05 * np.abs(ref).max()  # axial motion is second order in θ


def test_friction_keeps_the_far_fiber_still(fiber):
    """With the table's friction the same rotation moves the markers near the gripper, not those near the clip."""
    p = PlanarPhysicalPredictor(fiber)
    v = p.predict(_straight()[None], np.array([0.0, 0.0, 0.3]), gripper_yaw_rad=0.0)
    near, far = np.abs(v[9:12, 1]).max(), np.abs(v[1:5, 1]).max()
    assert near > 0 and far < 0.05 * near


def test_contract_rigid_ends_and_jacobian(fiber):
    p = PlanarPhysicalPredictor(fiber, dynamic=True, velocity_from_history=True)
    assert isinstance(p, Predictor) and p.m == 1
    kp = _arc()
    h = np.stack([kp, kp])
    yaw = 2.5 * fiber.length_m
    assert np.abs(p.predict(h, np.zeros(3), gripper_yaw_rad=yaw)).max() < 1e-12  # zero twist, at rest: no motion
    u = np.array([0.02, -0.01, 0.1])
    v = p.predict(h, u, gripper_yaw_rad=yaw)
    np.testing.assert_allclose(v[-1], u[:2], atol=1e-9)  # the gripper marker moves with the TCP point
    assert np.abs(v[0]).max() < 1e-12  # the clip does not
    f0, J = p.jacobian(h, u, gripper_yaw_rad=yaw)
    np.testing.assert_allclose(f0, v, atol=1e-12)
    assert J.shape == (26, 3) and np.all(np.abs(J).sum(axis=0) > 0)
    np.testing.assert_allclose(J[24:], np.eye(2, 3), atol=1e-6)  # the end marker's velocity is (vx, vy)


def test_bad_input_is_refused(fiber):
    p = PlanarPhysicalPredictor(fiber)
    with pytest.raises(ValueError, match="no gripper yaw"):
        p.predict(_arc()[None], np.zeros(3))
    bad = _arc()
    bad[3] = bad[2]
    with pytest.raises(ValueError, match="coincide"):
        p.predict(bad[None], np.zeros(3), gripper_yaw_rad=0.0)
    with pytest.raises(ValueError, match="velocity_from_history needs dynamic"):
        PlanarPhysicalPredictor(fiber, velocity_from_history=True)
    with pytest.raises(ValueError, match="lookahead_s must be >= dt_s"):
        PlanarPhysicalPredictor(fiber, lookahead_s=0.05)


def test_lookahead_rollout_is_the_mean_rate_over_its_span(fiber):
    """A 1 s rollout of a straight fiber pulled along its axis gives the same (uniform-stretch) rate as one tick: the
    taut response is linear in time."""
    one = PlanarPhysicalPredictor(fiber)
    long = PlanarPhysicalPredictor(fiber, lookahead_s=1.0)
    pull = np.array([0.002, 0.0, 0.0])
    np.testing.assert_allclose(long.predict(_straight()[None], pull, gripper_yaw_rad=0.0),
                               one.predict(_straight()[None], pull, gripper_yaw_rad=0.0), atol=0.02 * pull[0])



def _ctx(task, **kw):
    return reg.ControllerContext(task, n_controls(task.config.dimension), load_mpc_config(realtime=False), **kw)


def test_registry_builds_pure_physical_and_rod_physical():
    task = load_task("case4")
    built = reg.build("pure_physical", _ctx(task))
    src = built.controller.source
    assert isinstance(src, GripperYawSource) and isinstance(src.predictor, PlanarPhysicalPredictor)
    cfg = load(PlanarPhysicalConfig, config_root() / "controllers" / "pure_physical.yaml")
    assert src.predictor.dynamic == cfg.dynamic and src.predictor.sub == cfg.sub
    assert src.history_len == max(2, src.predictor.m + 1)
    fast = reg.build("rod_physical", _ctx(task)).controller.source
    assert isinstance(fast, GripperYawSource) and isinstance(fast.predictor, PlanarPhysicalPredictor)  # the same rod ...
    fcfg = load(PlanarPhysicalConfig, config_root() / "controllers" / "rod_physical.yaml")
    assert fast.predictor.lookahead_s == fcfg.lookahead_s == 0.1 and fast.predictor.sub == fcfg.sub  # ... one tick


def test_gripper_yaw_source_hands_the_kinematic_yaw_to_the_predictor(fiber):
    from coiler.core.types import Keypoints, Observation, SensorStatus

    p = PlanarPhysicalPredictor(fiber)
    src = GripperYawSource(p)
    kp = _arc()
    obs = Observation(Keypoints(kp, np.ones(13), SensorStatus.OK, 0.0), np.stack([kp, kp]), np.r_[kp[-1], 0.0], 1.5,
                      np.zeros(3), 0.0)
    f0, J, _ = src.linearize(obs, np.array([0.01, 0.0, 0.0]))
    f0_ref, J_ref = p.jacobian(obs.history_m, np.array([0.01, 0.0, 0.0]), gripper_yaw_rad=1.5)
    np.testing.assert_allclose(f0, f0_ref.ravel())
    np.testing.assert_allclose(J, J_ref)


def test_shipped_online_learning_settings_load_and_build():
    cfg = load(OnlineLearningConfig, config_root() / "controllers" / "online_learning.yaml")
    src = reg.build("online_learning", _ctx(load_task("case1"))).controller.source
    assert isinstance(src, OnlineJacobianSource)
    assert src.probe_ticks == cfg.probe_ticks and src.gain == cfg.gain
    assert src.probe_order == (cfg.probe_order or [0, 1, 2])


def test_probe_order_sets_the_sequence_and_is_validated(tmp_path):
    src = OnlineJacobianSource(26, 3, 0.1, probe_twist=np.array([0.02, 0.02, 0.2]), probe_ticks=1, probe_order=[2, 0, 1])
    seq = [src._probe_schedule(k) for k in range(7)]
    assert [int(np.flatnonzero(u)[0]) for u in seq[:6]] == [2, 2, 0, 0, 1, 1]
    assert [float(np.sign(u[np.flatnonzero(u)[0]])) for u in seq[:6]] == [1, -1, 1, -1, 1, -1]
    assert seq[6] is None
    with pytest.raises(ValueError, match="permutation"):
        OnlineJacobianSource(26, 3, 0.1, probe_twist=np.ones(3), probe_order=[0, 0, 1])
    configs = tmp_path / "configs"
    shutil.copytree(config_root(), configs)
    (configs / "controllers" / "online_learning.yaml").write_text("probe_twist: [0.02, 0.02, 0.2]\nprobe_order: [0, 1]\n")
    with pytest.raises(ConfigError, match=r"online_learning.yaml: field 'probe_order'"):
        reg.build("online_learning", _ctx(load_task("case1"), configs=configs))


@pytest.mark.parametrize("args, fragment", [(["--trajectories", "0"], "--trajectories"), (["--ticks", "1"], "--ticks"),
                                            (["--fiber", "nope"], "nope")])
def test_bench_planar_physical_bad_input_is_one_line_exit_2(args, fragment):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "coiler.cli", "bench", "planar-physical", *args, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-500:]
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]


def test_rod_physical_setting_is_the_same_rod_one_tick_from_rest(fiber):
    """The fast planar rod (configs/controllers/rod_physical.yaml): pure_physical's rod simulated one tick from rest.
    No motion without a twist, the gripper keypoint moves with the TCP, the clip keypoint stays, the speeds stay within
    a few times the TCP's, and the Jacobian's base point is the prediction (moved from the former planar rod's test)."""
    cfg = load(PlanarPhysicalConfig, config_root() / "controllers" / "rod_physical.yaml")
    p = cfg.build(fiber, 0.1)
    assert isinstance(p, Predictor) and p.lookahead_s == 0.1 and not p.velocity_from_history
    h = np.stack([_arc(), _arc()])
    p.set_gripper_yaw(2.5 * 0.6)  # the arc's end tangent
    assert np.abs(p.predict(h, np.zeros(3))).max() < 1e-12
    u = np.array([0.02, -0.01, 0.1])
    v = p.predict(h, u)
    np.testing.assert_allclose(v[-1], u[:2], atol=1e-9)
    assert np.abs(v[0]).max() < 1e-9
    assert np.all(np.linalg.norm(v, axis=1) <= np.linalg.norm(u[:2]) * 3)
    f0, _ = p.jacobian(h, u)
    np.testing.assert_allclose(f0, v, atol=1e-12)

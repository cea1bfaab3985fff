"""Fiber self-contact: a loop on the table pulled tight never sinks into itself by more than a tenth of its diameter.

The loop: a straight leg, one full turn of radius 7 cm that rises by one diameter so the end strand lies on the start
strand where they cross, a straight leg; both ends clamped to driven clamps (as the two-arm cell's grippers) that pull
10 cm apart each over 3 s, so the turn closes and the crossing strands press on each other. The clearance is the
minimum distance between non-adjacent segment axes minus the diameter (`sim_rig.contact`), measured every step. World
and fiber settings are the two-arm cell's shipped ones (configs/rig_dual.yaml). Measured: −0.06 mm (−0.06 d) with
self-contact; −1.00 mm (the strands pass through each other) without.
"""

import math

import numpy as np
import pybullet as p
import pytest

from coiler.core.config import load_named, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig
from sim_rig.contact import segment_distances_m, self_clearance_m
from sim_rig.dual_config import load_dual_rig_config
from sim_rig.fiber import FiberChain, FiberModelConfig, nominal_params


def _loop_nodes(length_m, radius_m, rest_z_m, rise_m, n=800):
    circ = 2 * math.pi * radius_m
    leg = 0.5 * (length_m - circ)
    pts = []
    for s in np.linspace(0.0, length_m, n):
        if s < leg:
            pts.append((s - leg, 0.0, rest_z_m))
        elif s < length_m - leg:
            th = (s - leg) / radius_m
            pts.append((radius_m * math.sin(th), radius_m * (1 - math.cos(th)), rest_z_m + rise_m * 0.5 * (1 - math.cos(0.5 * th))))
        else:
            pts.append((s - (length_m - leg), 0.0, rest_z_m + rise_m))
    return np.array(pts)


def _pull_loop_tight(self_collision: bool, pull_m=0.10, duration_s=3.0) -> tuple[float, float, float]:
    """(min clearance over the run m, final loop width across m, diameter m)."""
    cfg = load_dual_rig_config()
    model = cfg.fiber_model.model_copy(update={"self_collision": self_collision})
    hz = model.physics_hz
    c = p.connect(p.DIRECT)
    try:
        p.setPhysicsEngineParameter(fixedTimeStep=1 / hz, numSolverIterations=cfg.solver_iterations, contactERP=cfg.contact_erp,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        p.setGravity(0, 0, -cfg.gravity_m_s2, physicsClientId=c)
        table = p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c), -1, [0, 0, 0], physicsClientId=c)
        fib = load_named(FiberConfig, "fibers", "fiber_0p6")
        d = fib.diameter_m
        fiber = FiberChain(c, fib, model, nominal_params(fib), _loop_nodes(fib.length_m, 0.07, d / 2, 1.02 * d), 1 / hz,
                           fixed_start=False)
        fiber.match_surface_friction(table)
        assert self_clearance_m(fiber.node_positions_m(), d) > 0.0  # starts clear of itself
        fiber.attach_start_world()
        fiber.attach_end(-1, -1)
        p0, q0 = fiber.start_pose_world()
        p1, q1 = fiber.end_pose_world()
        worst = math.inf
        n = int(duration_s * hz)
        for k in range(n):
            a = (k + 1) / n
            fiber.move_start_clamp(p0 - [pull_m * a, 0.0, 0.0], q0)
            fiber.move_world_clamp(p1 + [pull_m * a, 0.0, 0.0], q1)
            fiber.apply_forces()
            p.stepSimulation(physicsClientId=c)
            worst = min(worst, self_clearance_m(fiber.node_positions_m(), d))
        width = float(np.ptp(fiber.node_positions_m()[:, 1]))
        return worst, width, d
    finally:
        p.disconnect(c)


def test_tight_loop_never_sinks_into_itself_by_a_tenth_of_the_diameter():
    worst, width, d = _pull_loop_tight(True)
    assert worst >= -0.1 * d, f"strands interpenetrate by {-worst * 1e3:.3f} mm"
    assert worst < 0.05 * d  # the strands did touch (the test pressed them together)
    assert width < 0.13  # the turn (14 cm across at the start) was pulled tighter but did not open


def test_without_self_contact_the_loop_passes_through_itself():
    worst, _, d = _pull_loop_tight(False)
    assert worst < -0.5 * d


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(3)
    a0, a1, b0, b1 = (rng.normal(size=(200, 3)) for _ in range(4))
    got = segment_distances_m(a0, a1, b0, b1)
    s = np.linspace(0, 1, 401)
    for k in range(0, 200, 20):
        pa = a0[k] + s[:, None] * (a1[k] - a0[k])
        pb = b0[k] + s[:, None] * (b1[k] - b0[k])
        brute = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=2))
        assert got[k] <= brute + 1e-12 and got[k] >= brute - 5e-3
    # parallel and crossing segments
    assert segment_distances_m(np.array([[0, 0, 0.0]]), np.array([[1, 0, 0.0]]), np.array([[0, 1, 0.0]]), np.array([[1, 1, 0.0]]))[0] == pytest.approx(1.0)
    assert segment_distances_m(np.array([[-1, 0, 0.0]]), np.array([[1, 0, 0.0]]), np.array([[0, -1, 0.5]]), np.array([[0, 1, 0.5]]))[0] == pytest.approx(0.5)


def test_self_collision_needs_every_segment_a_capsule():
    with pytest.raises(ConfigError, match="contact_every"):
        validate(FiberModelConfig, {"self_collision": True, "contact_every": 3}, "rig.yaml")
    assert not FiberModelConfig().self_collision  # the planar cell keeps it off

"""The one fiber → rod mapping (`coiler.core.rod_material`) against the fiber files' documented physics (a solid round
section: EI = E π d⁴/64, ρA = ρ π d²/4, GJ = E/(2(1+ν)) π d⁴/32, EA = E π d²/4, μ the file's, c_K = 2 ms × damping
ratio), and every rod consumer getting its material from it."""

from __future__ import annotations

import math

import pytest

from coiler.core.config import load_named
from coiler.core.errors import DataError
from coiler.core.rod_material import rod_material
from coiler.core.schemas import FiberConfig


@pytest.fixture(params=["fiber_0p6", "fiber_1p0", "fiber_0p6_stiff", "fiber_untrained_3d"])
def fiber(request) -> FiberConfig:
    return load_named(FiberConfig, "fibers", request.param)


def test_material_is_the_documented_physics_of_the_file(fiber):
    E, d, rho, nu = fiber.youngs_modulus_pa, fiber.diameter_m, fiber.density_kg_m3, fiber.poisson_ratio
    m = rod_material(fiber)
    assert m.bending_stiffness_nm2 == pytest.approx(E * math.pi * d**4 / 64.0, rel=1e-14)
    assert m.mass_per_length_kg_m == pytest.approx(rho * math.pi * d**2 / 4.0, rel=1e-14)
    assert m.torsional_stiffness_nm2 == pytest.approx(E / (2.0 * (1.0 + nu)) * math.pi * d**4 / 32.0, rel=1e-14)
    assert m.axial_stiffness_n == pytest.approx(E * math.pi * d**2 / 4.0, rel=1e-14)
    assert m.friction == fiber.friction
    assert m.damping_s == pytest.approx(2e-3 * fiber.damping_ratio, rel=1e-14)
    assert (m.radius_m, m.length_m) == (0.5 * d, fiber.length_m)


def test_the_shipped_fibers_physical_values():
    """fiber_0p6 at the centre of its trained range: E 2.5625 GPa, d 1 mm, ρ 1200 kg/m³, μ 0.35, damping ratio 1.05."""
    m = rod_material(load_named(FiberConfig, "fibers", "fiber_0p6"))
    assert m.bending_stiffness_nm2 == pytest.approx(1.25786e-4, rel=1e-5)  # 2.5625e9 · π · 1e-12 / 64 N·m²
    assert m.mass_per_length_kg_m == pytest.approx(9.42478e-4, rel=1e-5)  # 1200 · π · 1e-6 / 4 kg/m
    assert m.friction == 0.35 and m.damping_s == pytest.approx(2.1e-3, rel=1e-14)


def test_scales_and_overrides(fiber):
    base, m = rod_material(fiber), rod_material(fiber, stiffness_scale=1.5, friction=0.123, damping_scale=0.5, length_m=0.8)
    assert m.bending_stiffness_nm2 == pytest.approx(1.5 * base.bending_stiffness_nm2, rel=1e-14)
    assert m.torsional_stiffness_nm2 == pytest.approx(1.5 * base.torsional_stiffness_nm2, rel=1e-14)
    assert m.axial_stiffness_n == pytest.approx(1.5 * base.axial_stiffness_n, rel=1e-14)
    assert m.mass_per_length_kg_m == base.mass_per_length_kg_m  # density is not scaled
    assert (m.friction, m.length_m) == (0.123, 0.8)
    assert m.damping_s == pytest.approx(0.5 * base.damping_s, rel=1e-14)


def test_a_dataset_record_maps_like_its_fiber_file(fiber):
    """A dataset's fiber dict (the file's fields) gives the file's material; a record with EI and ρA given directly
    (recordings) keeps them; an unknown or incomplete record is a one-line DataError."""
    a, b = rod_material(fiber), rod_material(fiber.model_dump())
    for k in ("bending_stiffness_nm2", "mass_per_length_kg_m", "torsional_stiffness_nm2", "axial_stiffness_n", "damping_s"):
        assert getattr(b, k) == pytest.approx(getattr(a, k), rel=1e-14), k
    assert (b.friction, b.radius_m, b.length_m) == (a.friction, a.radius_m, a.length_m)
    direct = rod_material({"bending_stiffness_nm2": 2e-4, "mass_per_length_kg_m": 3e-3, "friction": 0.2})
    assert (direct.bending_stiffness_nm2, direct.mass_per_length_kg_m, direct.friction) == (2e-4, 3e-3, 0.2)
    assert direct.torsional_stiffness_nm2 is None and direct.damping_s is None
    assert rod_material({"bending_stiffness_nm2": 2e-4, "mass_per_length_kg_m": 3e-3}).friction is None
    for bad, fragment in (({"physical": "unknown"}, "unknown"), ({"youngs_modulus_pa": 1e9}, "needs"),
                          ({"bending_stiffness_nm2": -1.0, "mass_per_length_kg_m": 1.0}, "positive")):
        with pytest.raises(DataError, match=fragment) as err:
            rod_material(bad, where="probe")
        assert "\n" not in str(err.value) and str(err.value).startswith("probe")


def test_every_rod_consumer_takes_the_one_mapping(fiber):
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import DatasetMeta
    from coiler.predictor.physics_loss import RodParams
    from coiler.predictor.structured_fit import initial_theta
    from controllers.rod3d import Rod3DParams

    m = rod_material(fiber)
    p3 = Rod3DParams.from_config(fiber)
    assert (p3.bending_stiffness_nm2, p3.torsional_stiffness_nm2, p3.axial_stiffness_n, p3.mass_per_length_kg_m,
            p3.friction, p3.damping_s, p3.radius_m) == (m.bending_stiffness_nm2, m.torsional_stiffness_nm2,
                                                        m.axial_stiffness_n, m.mass_per_length_kg_m, m.friction,
                                                        m.damping_s, m.radius_m)
    rp = RodParams.from_fiber(fiber.model_dump())
    assert rp.bending_stiffness_nm2 == pytest.approx(m.bending_stiffness_nm2, rel=1e-14)
    assert rp.mass_per_length_kg_m == pytest.approx(m.mass_per_length_kg_m, rel=1e-14) and rp.friction == m.friction
    meta = DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), fiber=fiber.model_dump(),
                       control_layout=({"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                       control_names=("vx_m_s", "vy_m_s", "wz_rad_s"))
    th = initial_theta(meta, PredictorConfig())
    assert th["bending_from"] == "fiber"
    assert th["bending_m4_s2"] == pytest.approx(m.bending_stiffness_nm2 / m.mass_per_length_kg_m, rel=1e-14)
    assert th["friction"] == m.friction


def test_a_recorded_fiber_file_states_the_mappings_material():
    """A real recording's fiber file (`RecordedFiber`) with E, ρ and d: the dataset record gets EI and ρA of the one
    mapping, which then maps back to itself."""
    from coiler.predictor.recordings import RecordedFiber

    rec = RecordedFiber(name="cable", youngs_modulus_pa=1e8, density_kg_m3=1500.0, diameter_m=0.004).as_dict()
    assert rec["bending_stiffness_nm2"] == pytest.approx(1e8 * math.pi * 0.004**4 / 64.0, rel=1e-14)
    assert rec["mass_per_length_kg_m"] == pytest.approx(1500.0 * math.pi * 0.004**2 / 4.0, rel=1e-14)
    again = rod_material(rec)
    assert (again.bending_stiffness_nm2, again.mass_per_length_kg_m) == (rec["bending_stiffness_nm2"], rec["mass_per_length_kg_m"])

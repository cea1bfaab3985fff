"""Fiber files mean what they say: randomisation is a scale around the file's own nominal values (rig, synthetic data),
and the legacy absolute friction range is refused with a one-line migration hint."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from coiler.core.config import load, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig
from sim_rig.fiber import nominal_params, sample_params

ROOT = Path(__file__).resolve().parents[1]


def _fiber(**kw) -> FiberConfig:
    data = yaml.safe_load((ROOT / "configs/fibers/fiber_0p6.yaml").read_text())
    data.update(kw)
    return validate(FiberConfig, data, "test fiber")


def test_default_scale_keeps_the_shipped_fibers_interval():
    fib = _fiber()
    r = fib.randomization.friction_scale
    assert fib.friction * r.low == pytest.approx(0.2, abs=1e-12)
    assert fib.friction * r.high == pytest.approx(0.5, abs=1e-12)
    draws = [sample_params(fib, np.random.default_rng(s)).friction for s in range(200)]
    assert 0.2 - 1e-12 <= min(draws) and max(draws) <= 0.5 + 1e-12
    assert min(draws) < 0.22 and max(draws) > 0.48  # the whole interval is used


def test_friction_draws_are_around_the_files_own_friction():
    low, high = _fiber(friction=0.3), _fiber(friction=0.6)
    for s in range(20):
        a, b = sample_params(low, np.random.default_rng(s)), sample_params(high, np.random.default_rng(s))
        assert a.friction_scale == b.friction_scale  # same draw, same scale ...
        assert b.friction == pytest.approx(2.0 * a.friction, rel=1e-14)  # ... of a doubled nominal
        assert a.stiffness_scale == b.stiffness_scale and np.array_equal(a.marker_arclengths_m, b.marker_arclengths_m)
    draws = np.array([sample_params(high, np.random.default_rng(s)).friction for s in range(400)])
    assert 0.6 * 4 / 7 - 1e-12 <= draws.min() and draws.max() <= 0.6 * 10 / 7 + 1e-12
    assert draws.mean() == pytest.approx(0.6, abs=0.03)  # the file's value is the centre of its trials (scale mean 1)
    assert nominal_params(high).friction == 0.6 and nominal_params(high).friction_scale == 1.0


def test_a_custom_scale_is_used():
    fib = _fiber(friction=0.4, randomization={"friction_scale": {"low": 0.9, "high": 1.1}})
    draws = [sample_params(fib, np.random.default_rng(s)).friction for s in range(50)]
    assert 0.36 - 1e-12 <= min(draws) and max(draws) <= 0.44 + 1e-12


def test_legacy_absolute_friction_range_is_one_line_with_the_migration(tmp_path):
    data = yaml.safe_load((ROOT / "configs/fibers/fiber_0p6.yaml").read_text())
    data["randomization"] = {"friction": {"low": 0.2, "high": 0.5}}
    path = tmp_path / "old.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load(FiberConfig, path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and "friction_scale" in msg


def test_a_scale_that_takes_friction_past_its_range_is_refused_where_it_is_drawn(tmp_path):
    from coiler.tasks import load_task

    fib = _fiber(friction=1.5)  # 1.5 × 5/3 = 2.5 > 2: fine for a fiber that is never randomised ...
    assert nominal_params(fib).friction == 1.5
    with pytest.raises(ConfigError, match=r"friction_scale\.high"):  # ... refused where it is
        sample_params(fib, np.random.default_rng(0))
    assert _fiber(friction=1.5, randomization={"friction_scale": {"low": 0.8, "high": 1.3}}).friction_range() == pytest.approx((1.2, 1.95))
    fiber_path = tmp_path / "grippy.yaml"
    fiber_path.write_text(yaml.safe_dump({**fib.model_dump(exclude={"randomization"}), "name": "grippy"}))
    task = yaml.safe_load((ROOT / "configs/tasks/case1.yaml").read_text())
    task["fiber"] = str(fiber_path)
    task_path = tmp_path / "t.yaml"
    task_path.write_text(yaml.safe_dump(task))
    with pytest.raises(ConfigError) as err:  # a randomised task says so at load, before anything is built
        load_task(str(task_path))
    assert "\n" not in str(err.value) and "randomize_fiber" in str(err.value)
    task["randomize_fiber"] = False
    task_path.write_text(yaml.safe_dump(task))
    assert load_task(str(task_path)).fiber.friction == 1.5


def test_no_shipped_config_uses_the_absolute_range():
    for path in (ROOT / "configs").rglob("*.yaml"):
        doc = yaml.safe_load(path.read_text())
        rnd = doc.get("randomization") if isinstance(doc, dict) else None
        assert not (isinstance(rnd, dict) and "friction" in rnd), path


def test_synthetic_data_randomises_around_the_nominal_or_overridden_friction():
    from coiler.predictor.synthetic import make_dataset

    fib = _fiber(friction=0.6)
    _, trajs = make_dataset(fib, 6, 3, seed=1)
    mus = [t.fiber["friction"] for t in trajs.values()]
    assert all(0.6 * 4 / 7 - 1e-12 <= m <= 0.6 * 10 / 7 + 1e-12 for m in mus) and len(set(mus)) == 6
    _, over = make_dataset(fib, 6, 3, seed=1, friction=0.3)  # the override is the new nominal: same scales, half μ
    assert [t.fiber["friction"] for t in over.values()] == pytest.approx([m / 2 for m in mus], rel=1e-12)


# The shipped fibers' former file values and default scales (before the scales were centred on 1): the intervals the
# shipped models were trained on. Every reader of a scale range must still draw these intervals, seed for seed.
FORMER = {"youngs_modulus_pa": 2.5e9, "friction": 0.3, "damping_ratio": 1.0,
          "friction_scale": (2.0 / 3.0, 5.0 / 3.0), "stiffness_scale": (0.8, 1.25), "damping_scale": (0.7, 1.4)}


def test_default_scales_are_centred_on_one_and_the_file_is_the_centre():
    from coiler.core.schemas import FiberRandomization

    rnd = FiberRandomization()
    for r in (rnd.friction_scale, rnd.stiffness_scale, rnd.damping_scale):
        assert (r.low + r.high) / 2.0 == pytest.approx(1.0, abs=1e-15)
    for name in ("fiber_0p6", "fiber_1p0"):
        fib = load(FiberConfig, ROOT / f"configs/fibers/{name}.yaml")
        lo, hi = fib.friction_range()
        assert (lo + hi) / 2.0 == pytest.approx(fib.friction, rel=1e-14)
        draws = [sample_params(fib, np.random.default_rng(s)) for s in range(400)]
        for field, nominal, r in (("friction", fib.friction, rnd.friction_scale),
                                  ("damping_ratio", fib.damping_ratio, rnd.damping_scale),
                                  ("bending_stiffness_nm2", fib.bending_stiffness_nm2, rnd.stiffness_scale)):
            values = np.array([getattr(d, field) for d in draws])
            sigma_mean = nominal * (r.high - r.low) / math.sqrt(12 * len(values))  # uniform draws' standard error
            assert abs(values.mean() - nominal) < 4.0 * sigma_mean, field  # the file's value is the mean of its trials


@pytest.mark.parametrize("name", ["fiber_0p6", "fiber_1p0"])
def test_the_rig_draws_the_former_intervals_seed_for_seed(name):
    fib = load(FiberConfig, ROOT / f"configs/fibers/{name}.yaml")
    ei_per_e = fib.second_moment_m4
    assert fib.friction_range() == pytest.approx((0.2, 0.5), rel=1e-14)
    for s in range(50):
        new = sample_params(fib, np.random.default_rng(s))
        rng = np.random.default_rng(s)  # the former draw, replayed: same generator calls in the same order
        mu = FORMER["friction"] * rng.uniform(*FORMER["friction_scale"])
        ei = FORMER["youngs_modulus_pa"] * ei_per_e * rng.uniform(*FORMER["stiffness_scale"])
        zeta = FORMER["damping_ratio"] * rng.uniform(*FORMER["damping_scale"])
        assert new.friction == pytest.approx(mu, rel=1e-14)
        assert new.bending_stiffness_nm2 == pytest.approx(ei, rel=1e-14)
        assert new.damping_ratio == pytest.approx(zeta, rel=1e-14)


def test_synthetic_data_draws_the_former_intervals_seed_for_seed():
    from coiler.predictor.synthetic import make_dataset

    fib = load(FiberConfig, ROOT / "configs/fibers/fiber_0p6.yaml")
    meta, trajs = make_dataset(fib, 5, 2, seed=3)
    rng = np.random.default_rng(3)
    for t in trajs.values():  # the former per-trajectory draw order: stiffness, friction, damping
        ei = FORMER["youngs_modulus_pa"] * fib.second_moment_m4 * rng.uniform(*FORMER["stiffness_scale"])
        mu = FORMER["friction"] * rng.uniform(*FORMER["friction_scale"])
        zeta = FORMER["damping_ratio"] * rng.uniform(*FORMER["damping_scale"])
        assert t.fiber["bending_stiffness_nm2"] == pytest.approx(ei, rel=1e-14)
        assert t.fiber["friction"] == pytest.approx(mu, rel=1e-14)
        assert t.fiber["damping_ratio"] == pytest.approx(zeta, rel=1e-14)


def test_models_that_use_the_nominal_fiber_start_from_the_centre_of_the_trained_range():
    from coiler.core.rod_material import rod_material
    from controllers.rod3d import Rod3DParams

    fib = load(FiberConfig, ROOT / "configs/fibers/fiber_0p6.yaml")
    centre_ei = (2.0e9 + 3.125e9) / 2.0 * fib.second_moment_m4
    for p in (Rod3DParams.from_config(fib), rod_material(fib)):
        assert p.friction == pytest.approx(0.35, rel=1e-14)
        assert p.bending_stiffness_nm2 == pytest.approx(centre_ei, rel=1e-14)
        assert p.damping_s == pytest.approx(1.05 * 2e-3, rel=1e-14)  # damping ratio 1.05

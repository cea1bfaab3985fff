"""Config loading: valid files load; bad values, unknown keys, wrong types and missing files are one-line errors."""

import pytest

from coiler.core.config import load, load_named, resolve_named
from coiler.core.errors import ConfigError, UnknownNameError
from coiler.core.schemas import FiberConfig


def test_shipped_fibers_load_with_paper_material():
    """The paper's fiber (1 mm, ρ 1.2 g/cm³) with E at the centre of its trained range 2.0-3.125 GPa (2.5625 GPa),
    which holds the paper's 2.5 GPa."""
    for name, length in (("fiber_0p6", 0.6), ("fiber_1p0", 1.0)):
        fiber = load_named(FiberConfig, "fibers", name)
        assert fiber.length_m == length
        assert fiber.youngs_modulus_pa == 2.5625e9 and fiber.density_kg_m3 == 1200.0
        assert fiber.bending_stiffness_nm2 == pytest.approx(2.5625e9 * 3.14159265 * 1e-12 / 64, rel=1e-6)


@pytest.mark.parametrize(
    "body, fragment",
    [
        ("name: f\nlength_m: -1\n", "field 'length_m'"),
        ("name: f\nlength_m: 0.6\ncolour: red\n", "unknown key 'colour'"),
        ("name: f\nlength_m: long\n", "field 'length_m'"),
        ("length_m: 0.6\n", "field 'name': missing"),
        ("- a\n- b\n", "expected a mapping"),
        ("name: [unclosed\n", "not valid YAML"),
    ],
)
def test_bad_fiber_file_names_file_and_field(tmp_path, body, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load(FiberConfig, path)
    message = str(info.value)
    assert str(path) in message and fragment in message and "\n" not in message


def test_unknown_name_lists_known_ones():
    with pytest.raises(UnknownNameError, match="unknown fiber 'fiber_9'.*fiber_0p6"):
        resolve_named("fibers", "fiber_9")


def test_missing_file_is_config_error(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        resolve_named("fibers", str(tmp_path / "nope.yaml"))

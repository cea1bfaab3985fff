"""Cell files (configs/cells/): the shipped cells validate and say what the cells are; bad cell files are refused with
a one-line error; every task names a cell whose dimension is its own; a cell's rules are the ones its file lists."""

import numpy as np
import pytest

from coiler.cells import cell_names, load_cell
from coiler.core.config import config_root
from coiler.core.errors import ConfigError
from coiler.core.types import DUAL_TWIST, PLANAR_TWIST, ControlTarget
from coiler.safety import SafetyConfig, cell_rules, default_rules
from coiler.tasks import load_task


def test_the_shipped_cells():
    assert cell_names() == ["dual", "planar"]
    planar, dual = load_cell("planar"), load_cell("dual")
    assert (planar.dimension, planar.n_arms, planar.n_u, planar.twist_layout) == (2, 1, 3, PLANAR_TWIST)
    assert (dual.dimension, dual.n_arms, dual.n_u, dual.twist_layout) == (3, 2, 12, DUAL_TWIST)
    assert [a.holds_marker for a in planar.arms] == [-1] and [a.holds_marker for a in dual.arms] == [0, -1]
    for cell in (planar, dual):  # the files a cell names exist (it points at them rather than repeating them)
        for field in ("rig", "robots", "cameras", "perception", "mpc"):
            assert cell.path(field).is_file(), (cell.name, field)


@pytest.mark.parametrize("change, fragment", [
    ("  - twist: [vx_m_s, vy_m_s, vz_m_s]", "arms.0.twist"),  # vz is not a planar component
    ("  - twist: [vx_m_s, vx_m_s]", "arms.0.twist"),  # twice the same component
])
def test_bad_cell_files_are_one_line_errors(tmp_path, change, fragment):
    text = (config_root() / "cells" / "planar.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("  - twist: [vx_m_s, vy_m_s, wz_rad_s]", change))
    with pytest.raises(ConfigError) as info:
        load_cell(str(bad))
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_two_arms_holding_one_marker_are_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text((config_root() / "cells" / "dual.yaml").read_text().replace("holds_marker: 0 ", "holds_marker: -1 "))
    with pytest.raises(ConfigError, match="same marker"):
        load_cell(str(bad))


def test_every_task_names_a_cell_of_its_dimension():
    for path in sorted((config_root() / "tasks").glob("*.yaml")):
        task = load_task(str(path))
        assert task.cell_config.dimension == task.config.dimension and task.n_u == task.cell_config.n_u, path.name


def test_the_planar_cells_rules_are_the_one_arm_policy():
    """The planar cell's file gives the same rules, in the same order and with the same settings, as the one-arm policy."""
    n, length = 13, 0.6
    target = ControlTarget(np.zeros((n, 2)), np.ones(n), np.zeros(2), length, -np.ones(2), np.ones(2))
    cell = load_cell("planar")
    got = cell_rules(cell.safety.rules, [a.holds_marker for a in cell.arms], SafetyConfig(), n, length, target.clip_m, False)
    want = default_rules(SafetyConfig(), target, False)
    assert [type(r) for r in got] == [type(r) for r in want] and len(got) == 8
    for a, b in zip(got, want):
        assert _settings(a) == _settings(b), type(a).__name__


def _settings(rule) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in vars(rule).items()}


def test_a_task_of_another_cell_is_refused():
    task = load_task("case1")
    task.require_cell("planar")
    with pytest.raises(ConfigError, match="for the planar cell"):
        task.require_cell("dual")

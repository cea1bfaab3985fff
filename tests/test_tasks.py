"""Task files: shipped tasks load; wrong target shapes, unknown names and missing files are one-line errors."""

import pytest
import yaml

from coiler.core.config import config_root
from coiler.core.errors import ConfigError, UnknownNameError
from coiler.tasks import load_task


def _write(tmp_path, **over):
    body = {"name": "t", "fiber": "fiber_0p6", "target_m": [[0.04 * i, 0.0] for i in range(13)]}
    body.update(over)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


def test_user_task_file_loads(tmp_path):
    task = load_task(str(_write(tmp_path)))
    assert task.config.target.shape == (13, 2) and task.fiber.length_m == 0.6


@pytest.mark.parametrize(
    "over, fragment",
    [
        ({"target_m": [[0.0, 0.0, 0.0]] * 13}, "field 'target_m'"),
        ({"target_m": [[0.0, 0.0]] * 12}, "has 12 keypoints"),
        ({"keypoint_weights": [1.0] * 3}, "keypoint_weights"),
        ({"fiber": "fiber_9"}, "unknown fiber"),
        ({"tolerance_m": -1}, "field 'tolerance_m'"),
    ],
)
def test_bad_task_files(tmp_path, over, fragment):
    with pytest.raises((ConfigError, UnknownNameError)) as info:
        load_task(str(_write(tmp_path, **over)))
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_unknown_task_name():
    with pytest.raises(UnknownNameError, match="unknown task 'nope'"):
        load_task("nope")


def test_shipped_tasks_load():
    names = sorted(p.stem for p in (config_root() / "tasks").glob("*.yaml"))
    for name in names:
        task = load_task(name)
        assert task.config.target.shape == (task.fiber.n_markers, task.config.dimension)

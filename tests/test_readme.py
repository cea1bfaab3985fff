"""The README's Quick start and CI stay in step: CI runs exactly the README's test command."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("## Quick start")
    cmds, inside = [], False
    for line in lines[start:]:
        if line.startswith("```"):
            inside = not inside
            continue
        if inside:
            cmds.append(line.strip())
        if line.startswith("## ") and line != "## Quick start":
            break
    return cmds


def test_quick_start_has_two_commands_and_ci_runs_the_test_one():
    cmds = _readme_commands()
    assert len(cmds) == 2, cmds
    assert "coiler run --task case1" in cmds[0]
    assert "pytest" in cmds[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert cmds[1] in ci, "'.ci/run' must run the README's test command verbatim"

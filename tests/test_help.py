"""Help texts say what the options are: robot choices, units, what a seed randomises, the stillness thresholds."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from wrenchcal import cli
from wrenchcal.cli import main
from wrenchcal.robots import BUILTIN_ROBOTS

README = Path(__file__).resolve().parents[1] / "README.md"


def _help(*command: str) -> str:
    result = CliRunner().invoke(main, [*command, "--help"], terminal_width=1000)
    assert result.exit_code == 0, result.output
    return " ".join(result.output.split())


@pytest.mark.parametrize("command", sorted(name for name, c in main.commands.items() if any(p.name == "robot_name" for p in c.params)))
def test_robot_option_lists_the_built_in_robots_and_files(command) -> None:
    text = _help(command)
    line = text[text.index("--robot NAME|FILE"):]
    assert all(name in line for name in BUILTIN_ROBOTS) and "robot file" in line


def test_plan_help_states_the_move_time_unit_and_speeds() -> None:
    text = _help("plan")
    assert "Move times are in seconds" in text and "30 °/s" in text and "50 mm/s" in text


def test_calibrate_seed_says_what_it_randomises() -> None:
    text = _help("calibrate")
    assert re.search(r"--seed INTEGER RANGE Seed of the configurations drawn .*reference pool.*predicted accuracy", text)


@pytest.mark.parametrize("command", ["bag2csv", "still"])
def test_stillness_thresholds_are_options(command) -> None:
    text = _help(command)
    for option in ("--max-speed-mm-s", "--max-speed-deg-s", "--min-samples", "--min-still-s", "--settle-s", "--max-gap-s", "--speed-span-s"):
        assert option in text


def test_n_defaults_agree_with_the_readme_examples() -> None:
    """Every README example of plan and select (a payload plan aside) uses the command's default --n."""
    readme = README.read_text(encoding="utf-8")
    for command in ("plan", "select"):
        default = next(p.default for p in main.commands[command].params if p.name == "n_configs")
        examples = [m.group(0) for m in re.finditer(rf"wrenchcal {command}\b[^\n`|]*", readme) if "--fit payload" not in m.group(0)]
        given = {int(n.group(1)) for n in (re.search(r"--n (\d+)", e) for e in examples) if n}
        assert given == {default}, (command, default, examples)


def test_bare_wrenchcal_says_first_what_it_does(monkeypatch) -> None:
    """One line before the study starts: what, where, and how to see the commands."""
    calls = []
    monkeypatch.setattr(cli.reproduce, "callback", lambda **kwargs: calls.append(kwargs))
    result = CliRunner().invoke(main, [])
    assert result.exit_code == 0, result.output
    assert calls and calls[0]["out_dir"] == "wrenchcal-report"
    first = result.stderr.splitlines()[0]
    assert "MedRUE study" in first and str(Path("wrenchcal-report").absolute()) in first and "wrenchcal --help" in first

"""Joint files: every reader accepts the columns wrenchcal itself writes beside the joints; `forward` passes them through."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main
from wrenchcal.io import JOINT_FILE_EXTRA_COLUMNS, read_table
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools, pool_generator

ROBOT = get_robot("medrue")


def _rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="") as stream:
        lines = [row for row in csv.reader(line for line in stream if not line.startswith("#"))]
    return lines[0], lines[1:]


@pytest.fixture(scope="module")
def every_column(tmp_path_factory) -> Path:
    """A joint file of 40 valid configurations carrying every column of JOINT_FILE_EXTRA_COLUMNS (forward's output of a pool file)."""
    folder = tmp_path_factory.mktemp("joint_files")
    q = make_pools(ROBOT, 40, np.random.default_rng(3))[1].q[:40] / ROBOT.joints.to_si
    pool = folder / "pool.csv"
    extra = {"config_id": [f"k{i}" for i in range(len(q))], "pool_row": list(range(len(q))), "t_s": [0.5] * len(q),
             "alpha_deg": [1.25] * len(q), "beta_deg": [-2.0] * len(q), "gamma_deg": [180.0] * len(q), "layer": [3] * len(q)}
    header = ["config_id", *ROBOT.joints.columns, *[c for c in extra if c != "config_id"]]
    with pool.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for i, row in enumerate(q):
            writer.writerow([extra["config_id"][i], *[repr(float(v)) for v in row], *[extra[c][i] for c in header[1 + len(row):]]])
    out = folder / "all.csv"
    result = CliRunner().invoke(main, ["forward", "--joints", str(pool), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert set(_rows(out)[0]) == set(JOINT_FILE_EXTRA_COLUMNS) | set(ROBOT.joints.columns)
    return out


def test_forward_passes_extra_columns_through_and_recomputes_its_own(tmp_path, every_column) -> None:
    header, rows = _rows(every_column)
    assert header[: 1 + len(ROBOT.joints.columns)] == ["config_id", *ROBOT.joints.columns]
    assert rows[0][header.index("alpha_deg")] == "1.25" and rows[0][header.index("layer")] == "3" and rows[0][header.index("t_s")] == "0.5"
    nudged = tmp_path / "nudged.csv"  # forward's own columns in the input are recomputed, not copied
    text = every_column.read_text().splitlines()
    k = header.index("x_mm")
    lines = [text[0]] + [",".join(cell if j != k else "12345" for j, cell in enumerate(line.split(","))) for line in text[1:]]
    nudged.write_text("\n".join(lines) + "\n")
    again = tmp_path / "again.csv"
    result = CliRunner().invoke(main, ["forward", "--joints", str(nudged), "--out", str(again)])
    assert result.exit_code == 0, result.output
    assert again.read_bytes() == every_column.read_bytes()  # forward of forward's output: the same file


@pytest.mark.parametrize("command", [["plan", "--n", "12", "--pool"], ["identifiability", "--pool"]])
def test_pool_readers_accept_every_written_column(tmp_path, every_column, command) -> None:
    result = CliRunner().invoke(main, [*command, str(every_column)] + (["--out", str(tmp_path / "o.csv")] if command[0] == "plan" else []))
    assert result.exit_code == 0, result.output


def test_simulate_recording_reads_a_plan_with_written_columns(tmp_path, every_column) -> None:
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["simulate-recording", "--plan", str(every_column), "--out", str(out), "--samples", "2"])
    assert result.exit_code == 0, result.output
    numbers, texts, _ = read_table(out, ["config_id", *ROBOT.joints.columns, "Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm", "t_s"], text_columns=["config_id"])
    assert texts["config_id"][:2] == ["k0", "k0"]


def test_an_unknown_column_is_still_refused_in_one_line(tmp_path, every_column) -> None:
    bad = tmp_path / "bad.csv"
    text = every_column.read_text().splitlines()
    bad.write_text("\n".join([text[0] + ",colour"] + [line + ",red" for line in text[1:]]) + "\n")
    result = CliRunner().invoke(main, ["forward", "--joints", str(bad), "--out", str(tmp_path / "o.csv")])
    errors = result.stderr.splitlines()
    assert result.exit_code == 2 and len(errors) == 1 and errors[0].startswith("wrenchcal: error: ") and "unknown column(s): colour" in errors[0]


def test_the_cli_pool_is_the_studies_pool() -> None:
    """identifiability/select draw Ω from the `pools` stream of both studies: one seed, one Ω, one elimination order."""
    from wrenchcal.arm_study import streams
    from wrenchcal.study import _streams

    for seed in (0, 7):
        expected = pool_generator(seed).random(5)
        np.testing.assert_array_equal(_streams(seed)["pools"].random(5), expected)
        np.testing.assert_array_equal(np.random.default_rng(streams(seed)["pools"]).random(5), expected)

"""select --index I (task-oriented DETMAX) and its --target input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main

POOL = ["--pool-size", "400", "--no-cache"]


def run(args: list[str]):
    return CliRunner().invoke(main, args)


def one_error_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error:")]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    return lines[0]


@pytest.mark.parametrize(
    "content, message",
    [
        ("q1_mm,foo\n1,2\n", "unknown column"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n", "no data rows"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,170,170,170,170,0\n", "invalid at nominal"),
    ],
)
def test_bad_target_files_exit_2_with_one_line(tmp_path: Path, content: str, message: str) -> None:
    target = tmp_path / "target.csv"
    target.write_text(content)
    result = run(["select", "--index", "I", "--n", "20", "--out", str(tmp_path / "out.csv"), "--target", str(target), *POOL])
    assert message in one_error_line(result)
    assert not (tmp_path / "out.csv").exists()


def test_target_without_index_i_is_an_error(tmp_path: Path) -> None:
    target = tmp_path / "target.csv"
    target.write_text("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,0,0,0,0,0\n")
    result = run(["select", "--index", "O1", "--n", "20", "--out", str(tmp_path / "out.csv"), "--target", str(target), *POOL])
    assert "--index I only" in one_error_line(result)


@pytest.mark.slow
def test_index_i_lowers_the_predicted_target_variance_below_o1(tmp_path: Path) -> None:
    """On the same pool and target set, the I design's sqrt(phi) is at most O1's (I minimises it; same start)."""
    from wrenchcal.design import select_configurations
    from wrenchcal.jacobian import analyse_pool, position_task_weight
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot("medrue")
    whole, target = make_pools(robot, 400, pool_generator(0))
    _, blocks = analyse_pool(robot, whole)
    weight = position_task_weight(robot, target.q, blocks)
    prior = 1e-6 * np.einsum("nij,nij->j", blocks.blocks, blocks.blocks) / 400

    def phi(rows) -> float:
        stacked = blocks.blocks[rows].reshape(-1, blocks.blocks.shape[2])
        return float(np.trace(np.linalg.solve(stacked.T @ stacked + np.diag(prior), weight)))

    o1 = select_configurations(blocks.blocks, 20, "O1")
    task = select_configurations(blocks.blocks, 20, "I", target=weight)
    assert task.value == pytest.approx(np.sqrt(phi(task.indices)), rel=1e-9)
    assert phi(task.indices) < phi(o1.indices)
    result = run(["select", "--index", "I", "--n", "20", "--out", str(tmp_path / "out.csv"), *POOL])
    assert result.exit_code == 0, result.output

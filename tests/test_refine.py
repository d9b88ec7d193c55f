"""Poses beyond the pool (wrenchcal.refine, select --refine): gradient, never worse, valid poses, the workspace's contains."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from wrenchcal.design import select_configurations
from wrenchcal.jacobian import analyse_pool, position_task_weight
from wrenchcal.refine import (
    Criterion,
    RefineSettings,
    block_derivatives,
    joint_bounds,
    pose_validity,
    refine_robot_design,
    same_pose_tolerance,
    wrench_block_function,
    detmax_default_prior,
)
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools, pool_generator

SIZES = {"medrue": (300, 12), "ur5e": (300, 10)}


@lru_cache(maxsize=None)
def problem(name: str):
    robot = get_robot(name)
    size, n = SIZES[name]
    whole, target = make_pools(robot, size, pool_generator(0))
    _, blocks = analyse_pool(robot, whole)
    weight = position_task_weight(robot, target.q, blocks)
    return robot, whole, blocks, weight, n


def criterion_of(name: str, index: str) -> Criterion:
    _, _, blocks, weight, _ = problem(name)
    return Criterion("O1") if index == "O1" else Criterion("I", weight, detmax_default_prior(blocks.blocks))


def design_loss(criterion: Criterion, blocks: np.ndarray) -> float:
    return float(criterion.loss(np.einsum("nri,nrj->ij", blocks, blocks)))


@pytest.mark.parametrize("name", ["medrue", "ur5e"])
@pytest.mark.parametrize("index", ["O1", "I"])
def test_gradient_equals_central_differences_of_the_criterion(name: str, index: str) -> None:
    robot, whole, blocks, _, n = problem(name)
    criterion = criterion_of(name, index)
    block_function = wrench_block_function(robot, blocks.free, blocks.scale)
    q = whole.q[select_configurations(blocks.blocks, n, index, target=criterion.target).indices]
    loss, gradient = criterion.gradient(*block_derivatives(block_function, q, 1e-5))
    assert loss == pytest.approx(design_loss(criterion, block_function(q)), rel=1e-12)
    step = 1e-6
    numeric = np.empty_like(gradient)
    for i in range(3):  # three poses, every joint
        for k in range(q.shape[1]):
            plus, minus = q.copy(), q.copy()
            plus[i, k] += step
            minus[i, k] -= step
            numeric[i, k] = (design_loss(criterion, block_function(plus)) - design_loss(criterion, block_function(minus))) / (2 * step)
    scale = np.max(np.abs(numeric[:3]))
    assert scale > 0
    np.testing.assert_allclose(gradient[:3], numeric[:3], rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("name", [pytest.param("medrue", marks=pytest.mark.slow), "ur5e"])  # the MedRUE's: 1-2 s each (its gradient test stays)
@pytest.mark.parametrize("index", ["O1", "I"])
def test_refinement_improves_never_worsens_and_keeps_every_pose_valid_and_distinct(name: str, index: str) -> None:
    robot, whole, blocks, _, n = problem(name)
    criterion = criterion_of(name, index)
    block_function = wrench_block_function(robot, blocks.free, blocks.scale)
    selection = select_configurations(blocks.blocks, n, index, target=criterion.target, prior=criterion.prior)
    start = whole.q[selection.indices]
    result = refine_robot_design(robot, start, block_function, criterion, settings=RefineSettings(max_iterations=15))
    # the same criterion DETMAX reported: the start value is DETMAX's
    assert result.value_start == pytest.approx(selection.value, rel=1e-9)
    before, after = design_loss(criterion, block_function(start)), design_loss(criterion, block_function(result.q))
    assert after < before  # strictly better on these pools
    assert after == pytest.approx(result.loss_history[-1], rel=1e-12)
    assert np.all(np.diff(result.loss_history) <= 0)
    assert result.ratio > 1 and result.moved_poses > 0
    lower, upper = joint_bounds(robot)
    assert np.all((result.q >= lower) & (result.q <= upper))
    assert np.all(robot.forward(result.q).valid)
    assert np.all(robot.workspace.contains(robot, result.q))
    assert np.all(pose_validity(robot)(result.q))
    tolerance = same_pose_tolerance(robot)
    close = np.all(np.abs(result.q[:, None, :] - result.q[None, :, :]) < tolerance, axis=2)
    assert np.array_equal(close, np.eye(n, dtype=bool))


def test_a_design_at_its_optimum_is_returned_unchanged() -> None:
    """No strict improvement, no move: zero iterations leave the start design as it is."""
    robot, whole, blocks, _, n = problem("ur5e")
    start = whole.q[select_configurations(blocks.blocks, n, "O1").indices]
    result = refine_robot_design(robot, start, wrench_block_function(robot, blocks.free, blocks.scale), Criterion("O1"), settings=RefineSettings(max_iterations=0))
    assert np.array_equal(result.q, start) and result.moved_poses == 0 and result.ratio == 1.0


def test_a_pose_outside_the_limits_is_held_where_it_is() -> None:
    """A pool of the user's own may hold poses beyond the workspace: they stay, the others move."""
    robot, whole, blocks, _, n = problem("ur5e")
    start = whole.q[select_configurations(blocks.blocks, n, "O1").indices]
    start[0, 0] += 2 * np.pi if start[0, 0] < 0 else -2 * np.pi  # the same pose kinematically, outside the ±180° box, within the ±360° limits
    assert robot.forward(start[:1]).valid[0] and not robot.workspace.contains(robot, start[:1])[0]
    result = refine_robot_design(robot, start, wrench_block_function(robot, blocks.free, blocks.scale), Criterion("O1"), settings=RefineSettings(max_iterations=10))
    assert result.held_poses == 1 and np.array_equal(result.q[0], start[0])
    assert result.moved_poses > 0 and result.ratio > 1
    assert np.all(pose_validity(robot)(result.q[1:]))


@pytest.mark.parametrize("name", ["medrue", "ur5e"])
def test_contains_holds_for_the_pools_and_not_beyond_the_limits(name: str) -> None:
    robot, whole, _, _, _ = problem(name)
    workspace = robot.workspace
    assert np.all(workspace.contains(robot, whole.q))
    _, target = make_pools(robot, 50, pool_generator(1))
    assert np.all(workspace.contains(robot, target.q))
    if name == "ur5e":
        outside = whole.q[:5].copy()
        outside[:, 0] = workspace.upper[0] + 0.01  # out of the sampling box
        assert not np.any(workspace.contains(robot, outside))
        return
    from wrenchcal.rotations import euler_xyz

    result = robot.forward(whole.q[:20])
    lowest = min(workspace.whole["layers_z_mm"]) * 1e-3
    below = result.position.copy()
    below[:, 2] = lowest - 0.005  # 5 mm under the lowest layer
    solution = robot.inverse(below, result.rotation)
    reached = solution.q[np.all(np.isfinite(solution.q), axis=1)]
    assert reached.shape[0] > 0 and not np.any(workspace.contains(robot, reached))
    tilted = robot.inverse(result.position, euler_xyz(np.full(20, np.radians(35.0)), np.zeros(20), np.full(20, np.pi)))  # alpha beyond 30°
    reached = tilted.q[np.all(np.isfinite(tilted.q), axis=1)]
    assert reached.shape[0] > 0 and not np.any(workspace.contains(robot, reached))


# ------------------------------------------------------------------ select --refine

POOL = ["--pool-size", "400", "--no-cache"]


def run_cli(args: list[str]):
    from click.testing import CliRunner

    from wrenchcal.cli import main

    return CliRunner().invoke(main, args)


@pytest.mark.parametrize("index", ["O2", "O5"])
def test_refine_with_a_non_smooth_index_exits_2_with_one_line(tmp_path, index: str) -> None:
    result = run_cli(["select", "--index", index, "--refine", "--n", "20", "--out", str(tmp_path / "sel.csv"), *POOL])
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error:")]
    assert result.exit_code == 2, result.output
    assert lines == ["wrenchcal: error: --refine needs a smooth index: O1, I or I_orient"]
    assert not (tmp_path / "sel.csv").exists()


@pytest.mark.slow
def test_select_refine_round_trip_writes_valid_refined_poses_in_the_same_columns(tmp_path) -> None:
    import json

    from wrenchcal.io import read_joints

    robot = get_robot("medrue")
    plain, refined = tmp_path / "plain.csv", tmp_path / "refined.csv"
    args = ["select", "--index", "I", "--n", "20", *POOL]
    result = run_cli([*args, "--out", str(plain), "--json", str(tmp_path / "plain.json")])
    assert result.exit_code == 0, result.output
    result = run_cli([*args, "--refine", "--out", str(refined), "--json", str(tmp_path / "refined.json")])
    assert result.exit_code == 0, result.output
    header = [line for line in plain.read_text().splitlines() if not line.startswith("#")][0]
    assert [line for line in refined.read_text().splitlines() if not line.startswith("#")][0] == header  # same columns
    q_plain, _ = read_joints(str(plain), robot.joints.columns, robot.joints.to_si)
    q_refined, _ = read_joints(str(refined), robot.joints.columns, robot.joints.to_si)
    assert q_refined.shape == q_plain.shape and not np.allclose(q_refined, q_plain)
    assert np.all(pose_validity(robot)(q_refined))
    plain_doc, doc = json.loads((tmp_path / "plain.json").read_text()), json.loads((tmp_path / "refined.json").read_text())
    assert doc["chosen_pool_rows"] == plain_doc["chosen_pool_rows"]  # pool_row: the row each pose started from
    refine = doc["refine"]
    assert refine["value_before"] == pytest.approx(plain_doc["history"][-1], rel=1e-12)
    assert refine["value_after"] < refine["value_before"] and refine["ratio"] > 1
    assert refine["predicted_rms_mm"]["after"] < refine["predicted_rms_mm"]["before"]
    assert doc["prediction"]["predicted_rms_mm"] == pytest.approx(refine["predicted_rms_mm"]["after"], rel=1e-12)
    assert plain_doc["prediction"]["predicted_rms_mm"] == pytest.approx(refine["predicted_rms_mm"]["before"], rel=1e-9)
    moves = np.array([[row[c] for c in robot.joints.columns] for row in refine["joint_moves"]])
    np.testing.assert_allclose(moves, (q_refined - q_plain) / robot.joints.to_si, atol=1e-6)


def test_plan_refine_with_a_non_smooth_index_is_refused() -> None:
    from wrenchcal.errors import InputError
    from wrenchcal.plan import make_plan

    with pytest.raises(InputError, match="--refine needs a smooth index: O1, I or I_orient"):
        make_plan(get_robot("ur5e"), 10, "O4", pool_size=200, refine=True)


@pytest.mark.slow
def test_plan_refine_orders_refined_valid_poses_and_reports_the_gain() -> None:
    from wrenchcal.plan import make_plan

    robot = get_robot("ur5e")
    plain = make_plan(robot, 10, "O1", seed=0, pool_size=300)
    refined = make_plan(robot, 10, "O1", seed=0, pool_size=300, refine=True)
    assert refined.selection.indices.tolist() == plain.selection.indices.tolist()
    assert refined.refinement is not None and refined.refinement.result.value_start == pytest.approx(plain.value, rel=1e-12)
    assert refined.value > plain.value  # O1 of the (p, bias) blocks, strictly better
    assert np.all(pose_validity(robot)(refined.q))
    document = refined.as_dict()
    assert document["value"] == refined.value and document["refine"]["ratio"] > 1
    assert any(line.startswith("refined O1:") for line in refined.comments())

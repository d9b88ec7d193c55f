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


@pytest.mark.parametrize("name", ["medrue", "ur5e"])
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

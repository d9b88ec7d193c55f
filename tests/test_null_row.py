"""DETMAX on each block's informative rows (design.informative_rows): a gravity-wrench block has rank 5 of 6,
and dropping its left null direction changes no information matrix, no index and no choice."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from wrenchcal import design
from wrenchcal.design import DetmaxSettings, greedy_order, select_configurations
from wrenchcal.jacobian import analyse_pool
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools, pool_generator


def planted_null_blocks(size: int, params: int, seed: int, rows: int = 6) -> np.ndarray:
    """Correlated random blocks, each with its own left null vector ``u_i`` (``(I - u_i u_i^T) B_i``)."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, size=(size, 2))
    freq = rng.integers(-2, 3, size=(2 * params, 2))
    features = np.cos(angles @ freq.T + rng.uniform(0, 2 * np.pi, size=2 * params))
    blocks = (features @ rng.standard_normal((2 * params, rows * params))).reshape(size, rows, params)
    blocks += 0.3 * rng.standard_normal(blocks.shape)
    null = rng.standard_normal((size, rows))
    null /= np.linalg.norm(null, axis=1, keepdims=True)
    blocks -= null[:, :, None] * np.einsum("na,nak->nk", null, blocks)[:, None, :]
    return blocks / np.sqrt(np.einsum("nij,nij->j", blocks, blocks) / size)


def without_reduction(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(design, "informative_rows", lambda blocks, chunk_size=0: blocks)


@pytest.mark.parametrize("name", ["medrue", "ur5e", "panda"])
def test_robot_pool_blocks_lose_one_row_and_keep_every_information_matrix(name: str) -> None:
    robot = get_robot(name)
    whole, _ = make_pools(robot, 1500, pool_generator(0))
    blocks = analyse_pool(robot, whole)[1].blocks
    reduced = design.informative_rows(blocks, chunk_size=400)  # several chunks
    assert reduced.shape == (blocks.shape[0], 5, blocks.shape[2])
    full = np.einsum("nak,nal->nkl", blocks, blocks)
    kept = np.einsum("nak,nal->nkl", reduced, reduced)
    scale = np.abs(full).max(axis=(1, 2))[:, None, None]
    assert np.abs(kept - full).max() <= 1e-13 * scale.max()
    np.testing.assert_allclose(kept / scale, full / scale, rtol=0, atol=1e-13)


def test_blocks_of_full_rank_float32_blocks_and_single_rows_are_used_as_they_are() -> None:
    """A float32 pool is not reduced: its rounding leaves about 1e-7 in the null direction, and a reduced
    copy would add five sixths of the pool's memory to a 10^6 pool's (issue 12: at most 1.5 GB)."""
    rng = np.random.default_rng(0)
    full_rank = rng.standard_normal((300, 6, 10))
    assert design.informative_rows(full_rank, 128) is full_rank
    planted = planted_null_blocks(300, 10, 1)
    single = planted.astype(np.float32)
    assert design.informative_rows(single, 128) is single
    one_row = planted[:, :1].copy()
    assert design.informative_rows(one_row, 128) is one_row


def test_the_reduction_does_not_depend_on_the_callers_memory_layout() -> None:
    """A pool's fresh blocks are a parameter-major view, the cache's a C array: the same rows, bit for bit
    (else a warm `select` would print an O1 that differs from the cold one in the last digits)."""
    blocks = planted_null_blocks(3000, 11, 10)
    strided = np.ascontiguousarray(blocks.transpose(2, 1, 0)).transpose(2, 1, 0)
    assert not strided.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(design.informative_rows(strided, 700), design.informative_rows(blocks, 700))


def test_one_block_without_a_null_vector_after_the_probe_keeps_every_row() -> None:
    blocks = planted_null_blocks(500, 12, 2)
    assert design.informative_rows(blocks, 100).shape[1] == 5
    blocks[design.NULL_ROW_PROBE + 300] = np.random.default_rng(3).standard_normal((6, 12))
    assert design.informative_rows(blocks, 100) is blocks


def test_a_zero_block_and_huge_entries_are_handled_without_warnings() -> None:
    blocks = planted_null_blocks(200, 8, 4)
    blocks[7] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reduced = design.informative_rows(blocks, 64)
        assert reduced.shape[1] == 5
        np.testing.assert_array_equal(reduced[7], 0.0)
        huge = blocks * 1e200  # J J^T overflows: the reduction is skipped, not a NaN pool
        assert design.informative_rows(huge, 64) is huge


def test_solve_of_many_small_positive_definite_systems_equals_numpy() -> None:
    rng = np.random.default_rng(5)
    factors = rng.standard_normal((50, 6, 6))
    matrices = factors @ factors.transpose(0, 2, 1) + 0.01 * np.eye(6)
    rhs = rng.standard_normal(6)
    solution = design._solve_positive_definite(np.ascontiguousarray(matrices.transpose(1, 2, 0)), rhs)
    np.testing.assert_allclose(solution.T, np.linalg.solve(matrices, rhs), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("index", ["O1", "O2", "O3", "O4", "O5", "I"])
def test_every_index_chooses_the_design_of_the_full_blocks(index: str, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = planted_null_blocks(400, 14, 6)
    assert design.informative_rows(blocks, 16384).shape[1] == 5
    target = None
    if index == "I":
        weight = np.random.default_rng(7).standard_normal((3, 14))
        target = weight.T @ weight
    reduced = select_configurations(blocks, 12, index, target=target)
    without_reduction(monkeypatch)
    full = select_configurations(blocks, 12, index, target=target)
    np.testing.assert_array_equal(reduced.indices, full.indices)
    np.testing.assert_allclose(reduced.history, full.history, rtol=1e-9)
    np.testing.assert_allclose(list(reduced.observability.as_dict().values()), list(full.observability.as_dict().values()), rtol=1e-9)


def test_greedy_order_and_each_o1_addition_on_reduced_blocks_are_the_brute_force_argmax() -> None:
    blocks = planted_null_blocks(300, 10, 8)
    order = greedy_order(blocks, 8)
    ridge = DetmaxSettings().ridge * np.einsum("nij,nij->j", blocks, blocks) / blocks.shape[0]
    info = np.diag(ridge)
    for chosen in order:
        gains = np.array([np.linalg.slogdet(info + b.T @ b)[1] for b in blocks])
        gains[[int(c) for c in order[: list(order).index(chosen)]]] = -np.inf
        assert int(chosen) == int(np.argmax(gains))
        info = info + blocks[chosen].T @ blocks[chosen]


def test_the_medrue_pool_gives_the_same_o1_design_with_and_without_the_reduction(monkeypatch: pytest.MonkeyPatch) -> None:
    robot = get_robot("medrue")
    whole, _ = make_pools(robot, 3000, pool_generator(0))
    blocks = analyse_pool(robot, whole)[1].blocks
    reduced = select_configurations(blocks, 30)
    without_reduction(monkeypatch)
    full = select_configurations(blocks, 30)
    np.testing.assert_array_equal(reduced.indices, full.indices)
    assert reduced.value == pytest.approx(full.value, rel=1e-12)

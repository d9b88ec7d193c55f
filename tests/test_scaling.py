"""The column scaling of Eq. 27 and the numerical rank (wrenchcal.scaling): one home for both."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal import observability, scaling


def _jacobian(rng: np.random.Generator) -> np.ndarray:
    jac = rng.normal(size=(60, 7)) * np.array([1e-3, 1.0, 5e2, 1.0, 3.0, 1e-1, 1.0])
    jac[:, 3] = 0.0
    return jac


def test_column_norms_is_the_sum_of_squares_bit_for_bit() -> None:
    jac = _jacobian(np.random.default_rng(0))
    np.testing.assert_array_equal(scaling.column_norms(jac), np.sqrt(np.sum(jac**2, axis=0)))


def test_scale_columns_gives_unit_columns_and_keeps_zero_columns() -> None:
    jac = _jacobian(np.random.default_rng(1))
    scaled, column = scaling.scale_columns(jac)
    assert column.zero_columns == (3,)
    np.testing.assert_array_equal(column.is_zero, np.arange(7) == 3)
    norms = np.linalg.norm(scaled, axis=0)
    np.testing.assert_allclose(np.delete(norms, 3), 1.0, rtol=1e-14)
    assert norms[3] == 0.0 and column.scale[3] == 1.0
    np.testing.assert_array_equal(column.unscale(scaled), scaled / column.scale)


def test_observability_reexports_the_same_objects() -> None:
    assert observability.column_scale is scaling.column_scale
    assert observability.ColumnScale is scaling.ColumnScale
    assert observability.DEFAULT_ZERO_ATOL == scaling.DEFAULT_ZERO_ATOL


def test_pool_block_scale_is_the_stacked_norm_over_sqrt_n() -> None:
    blocks = np.random.default_rng(2).normal(size=(40, 6, 5))
    expected = scaling.column_norms(blocks.reshape(-1, 5)) / np.sqrt(40)
    np.testing.assert_allclose(scaling.pool_block_scale(blocks), expected, rtol=1e-14)


@pytest.mark.parametrize("true_rank", [1, 3, 5])
def test_numerical_rank_of_a_product_of_known_rank(true_rank: int) -> None:
    rng = np.random.default_rng(true_rank)
    matrix = rng.normal(size=(30, true_rank)) @ rng.normal(size=(true_rank, 5))
    scaled, _ = scaling.scale_columns(matrix)
    sigma = scaling.singular_values(scaled)
    assert np.all(np.diff(sigma) <= 0)
    assert scaling.numerical_rank(sigma) == true_rank
    # a reference larger than sigma_1 raises the threshold
    assert scaling.numerical_rank(sigma, 0.5, largest=1e9 * sigma[0]) == 0


def test_column_scale_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        scaling.column_scale(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        scaling.column_scale(np.ones(3))
    with pytest.raises(ValueError, match="zero_atol"):
        scaling.column_scale(np.ones((3, 2)), zero_atol=1.0)

"""Tests of wrenchcal.observability: indices O1-O5 (paper Eq. 25) and column scaling (Eq. 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wrenchcal.observability import (
    DEFAULT_ZERO_ATOL,
    INDEX_NAMES,
    ObservabilityIndices,
    column_scale,
    indices_of_jacobian,
    observability_indices,
    singular_values_of,
)

RTOL = 1e-12


def direct_indices(jacobian: np.ndarray, n: int) -> dict[str, float]:
    """The five formulas written out on numpy's SVD (the reference)."""
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    m = jacobian.shape[1]
    return {
        "O1": float(np.prod(sigma) ** (1.0 / m) / math.sqrt(n)),
        "O2": float(sigma[-1] / sigma[0]),
        "O3": float(sigma[-1]),
        "O4": float(sigma[-1] ** 2 / sigma[0]),
        "O5": float(1.0 / np.sum(1.0 / sigma)),
    }


@pytest.mark.parametrize("shape", [(6, 6), (60, 7), (600, 29)])
def test_indices_match_direct_svd_formulas(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(1)
    jac = rng.standard_normal(shape) * rng.uniform(0.1, 10.0, size=shape[1])
    n = shape[0] // 6
    got = indices_of_jacobian(jac, n).as_dict()
    want = direct_indices(jac, n)
    for name in INDEX_NAMES:
        assert got[name] == pytest.approx(want[name], rel=1e-10), name


def test_as_dict_has_the_index_names_in_order() -> None:
    values = observability_indices([3.0, 2.0, 1.0], 1).as_dict()
    assert tuple(values) == INDEX_NAMES == ("O1", "O2", "O3", "O4", "O5")
    assert all(isinstance(v, float) for v in values.values())


def test_small_case_by_hand() -> None:
    got = observability_indices([4.0, 1.0], 4)
    assert got == ObservabilityIndices(O1=1.0, O2=0.25, O3=1.0, O4=0.25, O5=0.8)


def test_singular_value_order_does_not_matter() -> None:
    assert observability_indices([1.0, 5.0, 2.0], 3) == observability_indices([5.0, 2.0, 1.0], 3)


@pytest.mark.parametrize("magnitude", [1e200, 1e-200])
def test_o1_uses_a_log_sum_and_neither_overflows_nor_underflows(magnitude: float) -> None:
    sigma = np.full(49, magnitude)
    assert np.prod(sigma) in (0.0, np.inf)  # the naive product fails
    got = observability_indices(sigma, 100)
    assert got.O1 == pytest.approx(magnitude / 10.0, rel=1e-12)
    assert got.O2 == pytest.approx(1.0)


def test_a_zero_singular_value_makes_every_index_zero() -> None:
    got = observability_indices([2.0, 1.0, 0.0], 5)
    assert got.as_dict() == dict.fromkeys(INDEX_NAMES, 0.0)


def test_fewer_rows_than_parameters_is_rank_deficient() -> None:
    rng = np.random.default_rng(2)
    jac = rng.standard_normal((6, 8))
    assert singular_values_of(jac).shape == (8,)
    assert indices_of_jacobian(jac, 1).O3 == 0.0


def test_singular_values_of_a_tall_matrix_go_through_qr_unchanged() -> None:
    rng = np.random.default_rng(3)
    jac = rng.standard_normal((3000, 12)) @ np.diag(np.logspace(-3, 3, 12))
    np.testing.assert_allclose(singular_values_of(jac), np.linalg.svd(jac, compute_uv=False), rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    factor=st.floats(1e-3, 1e3),
    m=st.integers(1, 8),
)
def test_indices_scale_as_their_definitions_say(seed: int, factor: float, m: int) -> None:
    """Scaling J by c scales O1, O3, O4, O5 by c and leaves O2 (in [0, 1]) unchanged."""
    rng = np.random.default_rng(seed)
    jac = rng.standard_normal((6 * m + 6, m))
    base = indices_of_jacobian(jac, m + 1)
    scaled = indices_of_jacobian(factor * jac, m + 1)
    for name in ("O1", "O3", "O4", "O5"):
        assert getattr(scaled, name) == pytest.approx(factor * getattr(base, name), rel=1e-9)
    assert scaled.O2 == pytest.approx(base.O2, rel=1e-9)
    assert 0.0 < base.O2 <= 1.0
    assert base.O4 <= base.O3 * (1 + 1e-12) and base.O5 <= base.O3 * (1 + 1e-12)


def test_column_scale_is_eq_27() -> None:
    rng = np.random.default_rng(4)
    jac = rng.standard_normal((120, 5)) * np.array([1e-4, 1.0, 3.0, 1e3, 0.5])
    cs = column_scale(jac)
    np.testing.assert_allclose(cs.scale, np.sqrt((jac**2).sum(axis=0)), rtol=RTOL)
    np.testing.assert_allclose(np.linalg.norm(cs.apply(jac), axis=0), 1.0, rtol=RTOL)
    assert cs.zero_columns == ()
    delta_scaled = rng.standard_normal(5)
    np.testing.assert_allclose(cs.unscale(delta_scaled), delta_scaled / cs.scale, rtol=RTOL)


def test_column_scale_applies_to_stacked_blocks() -> None:
    rng = np.random.default_rng(5)
    blocks = rng.standard_normal((10, 6, 4))
    cs = column_scale(blocks.reshape(-1, 4))
    scaled = cs.apply(blocks)
    assert scaled.shape == blocks.shape
    np.testing.assert_allclose(np.linalg.norm(scaled.reshape(-1, 4), axis=0), 1.0, rtol=RTOL)


def test_zero_columns_get_scale_one_and_are_reported() -> None:
    rng = np.random.default_rng(6)
    jac = rng.standard_normal((30, 4))
    jac[:, 1] = 0.0
    jac[:, 3] = 1e-12 * rng.standard_normal(30)  # below DEFAULT_ZERO_ATOL relative to the others
    cs = column_scale(jac)
    assert cs.zero_columns == (1, 3)
    assert cs.scale[1] == 1.0 and cs.scale[3] == 1.0
    assert cs.norms[1] == 0.0
    assert np.all(np.isfinite(cs.apply(jac)))
    assert column_scale(jac, zero_atol=0.0).zero_columns == (1,)
    assert DEFAULT_ZERO_ATOL > 1e-12


def test_an_all_zero_jacobian_has_only_zero_columns() -> None:
    cs = column_scale(np.zeros((6, 3)))
    assert cs.zero_columns == (0, 1, 2)
    np.testing.assert_array_equal(cs.scale, np.ones(3))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: observability_indices(np.ones((2, 2)), 1), r"shape \(m,\)"),
        (lambda: observability_indices([], 1), r"m >= 1"),
        (lambda: observability_indices([1.0, -1.0], 1), "non-negative"),
        (lambda: observability_indices([1.0, np.nan], 1), "finite"),
        (lambda: observability_indices([1.0], 0), "n_configs must be >= 1"),
        (lambda: observability_indices([1.0], 2.0), "n_configs must be an integer"),
        (lambda: observability_indices([1.0], True), "n_configs must be an integer"),
        (lambda: indices_of_jacobian(np.ones(6), 1), r"shape \(rows, m\); got shape \(6,\)"),
        (lambda: indices_of_jacobian(np.ones((6, 0)), 1), "at least one column"),
        (lambda: indices_of_jacobian(np.full((6, 2), np.inf), 1), "finite"),
        (lambda: column_scale(np.ones((6, 2)), zero_atol=1.0), r"zero_atol must be in \[0, 1\)"),
        (lambda: column_scale(np.ones((6, 2))).apply(np.ones((6, 3))), "m=2"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()

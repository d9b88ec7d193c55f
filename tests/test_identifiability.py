"""Tests of wrenchcal.identifiability: the identifiable parameter set of paper §4.1."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wrenchcal.identifiability import (
    REASON_NO_EFFECT,
    REASON_REDUNDANT,
    IdentifiabilitySettings,
    identifiable_parameters,
)

ROWS = 240


def random_columns(count: int, seed: int, rows: int = ROWS) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((rows, count))


def reference_elimination(jac: np.ndarray, opts: IdentifiabilitySettings) -> tuple[list[int], list[float]]:
    """The §4.1 loop written with a direct SVD of the tall scaled matrix at every trial."""
    norms = np.linalg.norm(jac, axis=0)
    kept = [j for j in range(jac.shape[1]) if norms[j] > opts.zero_atol * norms.max()]
    scaled = jac / np.where(norms > 0, norms, 1.0)
    sigma = np.linalg.svd(scaled[:, kept], compute_uv=False)
    threshold = opts.rank_rtol * sigma[0]
    rank = int(np.sum(sigma > threshold))
    removed, conditions = [], []
    while len(kept) > rank:
        keys = []
        for pos in range(len(kept)):
            s = np.linalg.svd(scaled[:, kept[:pos] + kept[pos + 1 :]], compute_uv=False)
            keys.append(s[0] / s[rank - 1] if np.sum(s > threshold) == rank else np.inf)
        keys = np.array(keys)
        pos = int(np.flatnonzero(keys <= keys.min() * (1 + opts.tie_rtol))[-1])
        removed.append(kept.pop(pos))
        s = np.linalg.svd(scaled[:, kept], compute_uv=False)
        conditions.append(s[0] / s[-1] if len(kept) == rank else np.inf)
    return removed, conditions


def test_full_rank_matrix_eliminates_nothing() -> None:
    jac = random_columns(7, seed=0) * np.logspace(-3, 3, 7)
    result = identifiable_parameters(jac)
    assert result.eliminated == ()
    assert result.rank == 7
    assert result.identifiable == tuple(range(7))
    assert result.identifiable_names == tuple(f"p{j}" for j in range(7))
    assert result.condition_before == pytest.approx(result.condition_after)
    scaled = jac / np.linalg.norm(jac, axis=0)
    sigma = np.linalg.svd(scaled, compute_uv=False)
    np.testing.assert_allclose(result.singular_values, sigma, rtol=1e-10)
    assert result.condition_after == pytest.approx(sigma[0] / sigma[-1], rel=1e-10)
    np.testing.assert_allclose(result.scale, np.linalg.norm(jac, axis=0), rtol=1e-10)


def test_duplicated_column_is_redundant_and_the_later_copy_goes() -> None:
    base = random_columns(4, seed=1)
    jac = np.column_stack([base, base[:, 1]])
    result = identifiable_parameters(jac, ["a", "b", "c", "d", "b_copy"])
    assert result.rank == 4
    assert result.eliminated_names == ("b_copy",)
    (elim,) = result.eliminated
    assert (elim.index, elim.reason) == (4, REASON_REDUNDANT)
    assert elim.condition_after == pytest.approx(result.condition_after)
    assert np.isinf(result.condition_before)


def test_collinear_column_with_another_scale_is_redundant() -> None:
    base = random_columns(3, seed=2)
    jac = np.column_stack([base[:, 0], -250.0 * base[:, 2], base[:, 1], base[:, 2]])
    result = identifiable_parameters(jac)
    assert result.rank == 3
    assert [(e.index, e.reason) for e in result.eliminated] == [(3, REASON_REDUNDANT)]


def test_column_equal_to_a_sum_of_two_others() -> None:
    """With orthogonal a, b of equal norm, dropping a+b leaves the best conditioned pair."""
    q, _ = np.linalg.qr(random_columns(4, seed=3))
    a, b, c, d = q.T * 3.0
    jac = np.column_stack([a, a + b, b, c, d])
    result = identifiable_parameters(jac, ["a", "a+b", "b", "c", "d"])
    assert result.eliminated_names == ("a+b",)
    assert result.condition_after == pytest.approx(1.0)


def test_zero_column_has_no_effect() -> None:
    jac = random_columns(4, seed=4)
    jac[:, 2] = 0.0
    jac[:, 0] *= 1e-12  # relatively negligible: below zero_atol
    result = identifiable_parameters(jac, ["w", "x", "y", "z"])
    assert [(e.name, e.reason) for e in result.eliminated] == [("w", REASON_NO_EFFECT), ("y", REASON_NO_EFFECT)]
    assert np.isinf(result.eliminated[0].condition_after)  # another zero column is still there
    assert result.eliminated[1].condition_after == pytest.approx(result.condition_before)
    assert result.identifiable_names == ("x", "z")
    assert result.scale[2] == 1.0


def test_planted_redundancies_together_with_their_reasons() -> None:
    base = random_columns(6, seed=5)
    jac = np.column_stack(
        [
            base,  # 0-5 independent
            base[:, 0],  # 6: duplicate of 0
            base[:, 1] + base[:, 2],  # 7: sum of two others
            np.zeros(ROWS),  # 8: no effect
            3.7 * base[:, 3],  # 9: collinear, other scale
        ]
    )
    result = identifiable_parameters(jac)
    assert result.rank == 6
    reasons = {e.index: e.reason for e in result.eliminated}
    assert reasons.pop(8) == REASON_NO_EFFECT
    assert set(reasons.values()) == {REASON_REDUNDANT}
    assert 6 in reasons and 9 in reasons  # the later copies
    assert len(set(reasons) & {1, 2, 7}) == 1  # one of a, b, a+b
    assert len(result.identifiable) == result.rank == result.singular_values.shape[0]
    assert result.eliminated[0].index == 8  # zero columns come first
    kept = jac[:, result.identifiable] / result.scale[list(result.identifiable)]
    assert np.linalg.matrix_rank(kept) == 6


def test_r_factor_shortcut_equals_direct_svd_of_the_tall_matrix() -> None:
    base = random_columns(8, seed=6, rows=600) * np.logspace(-2, 2, 8)
    mix = base @ np.random.default_rng(7).standard_normal((8, 5))  # 5 combinations of the 8
    jac = np.column_stack([base, mix])
    opts = IdentifiabilitySettings()
    result = identifiable_parameters(jac, settings=opts)
    removed, conditions = reference_elimination(jac, opts)
    assert [e.index for e in result.eliminated] == removed
    np.testing.assert_allclose([e.condition_after for e in result.eliminated], conditions, rtol=1e-8)
    direct = np.linalg.svd(jac[:, result.identifiable] / np.linalg.norm(jac[:, result.identifiable], axis=0), compute_uv=False)
    np.testing.assert_allclose(result.singular_values, direct, rtol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_invariant_to_column_scaling_of_the_input(seed: int) -> None:
    """Any signs and scales over 6 decades (every column stays far above zero_atol * the largest)."""
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((120, 6))
    jac = np.column_stack([base, base[:, :2] @ rng.standard_normal((2, 2)), np.zeros(120), base[:, 4]])
    factors = rng.choice([-1.0, 1.0], size=jac.shape[1]) * 10.0 ** rng.uniform(-3, 3, size=jac.shape[1])
    plain = identifiable_parameters(jac)
    scaled = identifiable_parameters(jac * factors)
    assert scaled.identifiable == plain.identifiable
    assert [(e.index, e.reason) for e in scaled.eliminated] == [(e.index, e.reason) for e in plain.eliminated]
    np.testing.assert_allclose(scaled.singular_values, plain.singular_values, rtol=1e-7)
    assert scaled.condition_after == pytest.approx(plain.condition_after, rel=1e-7)
    np.testing.assert_allclose(scaled.scale[:-2], plain.scale[:-2] * np.abs(factors[:-2]), rtol=1e-9)


def test_fewer_rows_than_columns_keeps_as_many_parameters_as_rows() -> None:
    jac = random_columns(7, seed=8, rows=4)
    result = identifiable_parameters(jac)
    assert result.rank == 4
    assert len(result.identifiable) == 4
    assert all(e.reason == REASON_REDUNDANT for e in result.eliminated)
    assert np.isinf(result.condition_before) and np.isfinite(result.condition_after)


def test_a_tall_jacobian_is_handled_through_its_r_factor() -> None:
    """40,000 x 49 with 20 planted dependencies: one QR, then small SVDs only."""
    rng = np.random.default_rng(9)
    base = rng.standard_normal((40_000, 29))
    mixing = np.zeros((29, 20))
    for col in range(20):
        mixing[rng.choice(29, size=3, replace=False), col] = rng.uniform(0.5, 2.0, size=3)
    jac = np.column_stack([base, base @ mixing])
    result = identifiable_parameters(jac)
    assert result.rank == 29
    assert len(result.eliminated) == 20
    assert all(e.reason == REASON_REDUNDANT for e in result.eliminated)
    assert np.isfinite(result.condition_after)


def gravity_wrench_jacobian(n_configs: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """Finite-difference Jacobian of the gravity wrench of a tool on a wrist of random attitude.

    Parameters: base translation (no effect), base yaw about world z (no effect),
    base pitch and roll, tool mass, gravity centre p_G and sensor origin p_S
    (only p_G - p_S matters).
    """
    rng = np.random.default_rng(seed)
    attitudes = rng.uniform(-np.pi, np.pi, size=(n_configs, 3))

    def rot(axis: int, angle: float) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        r = np.eye(3)
        r[i, i] = r[j, j] = c
        r[i, j], r[j, i] = -s, s
        return r

    def wrench(p: np.ndarray) -> np.ndarray:
        base = rot(2, p[3]) @ rot(1, p[4]) @ rot(0, p[5])
        out = []
        for a in attitudes:
            r = base @ rot(2, a[0]) @ rot(1, a[1]) @ rot(0, a[2])
            f = r.T @ np.array([0.0, 0.0, -9.81 * p[6]])
            out.append(np.concatenate([f, np.cross(p[7:10] - p[10:13], f)]))
        return np.concatenate(out)

    names = ["x0", "y0", "z0", "yaw0", "pitch0", "roll0", "m", "xG", "yG", "zG", "xS", "yS", "zS"]
    nominal = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.365, 0.01, 0.02, 0.08, 0.0, 0.0, 0.03])
    step = 1e-6
    columns = [(wrench(nominal + step * e) - wrench(nominal - step * e)) / (2 * step) for e in np.eye(13)]
    return np.column_stack(columns), names


def test_the_gravity_wrench_cannot_see_base_translation_yaw_or_p_s_apart_from_p_g() -> None:
    jac, names = gravity_wrench_jacobian(40, seed=10)
    result = identifiable_parameters(jac, names, settings=IdentifiabilitySettings(zero_atol=1e-7))
    no_effect = {e.name for e in result.eliminated if e.reason == REASON_NO_EFFECT}
    redundant = {e.name for e in result.eliminated if e.reason == REASON_REDUNDANT}
    assert no_effect == {"x0", "y0", "z0", "yaw0"}
    assert redundant == {"xS", "yS", "zS"}  # tie with p_G: the later-listed copy goes
    assert result.identifiable_names == ("pitch0", "roll0", "m", "xG", "yG", "zG")


def test_an_ambiguous_numerical_rank_is_reported() -> None:
    """Four nearly collinear unit columns whose sigma_2 sits just above the threshold."""
    theta = 1e-3
    angles = theta * np.arange(4)
    jac = np.vstack([np.cos(angles), np.sin(angles)])
    sigma = np.linalg.svd(jac, compute_uv=False)
    drops = [np.linalg.svd(np.delete(jac, j, axis=1), compute_uv=False)[1] for j in range(4)]
    rtol = 0.5 * (max(drops) + sigma[1]) / sigma[0]  # between every sigma_2 after a removal and sigma_2
    with pytest.raises(ValueError, match="numerical rank 2 is ambiguous"):
        identifiable_parameters(jac, settings=IdentifiabilitySettings(rank_rtol=rtol))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: identifiable_parameters(np.ones(5)), r"shape \(rows, P\); got shape \(5,\)"),
        (lambda: identifiable_parameters(np.ones((0, 3))), "at least one row and one column"),
        (lambda: identifiable_parameters(np.full((3, 2), np.nan)), "finite"),
        (lambda: identifiable_parameters(np.zeros((3, 2))), "no non-zero column"),
        (lambda: identifiable_parameters(np.eye(3), ["a", "b"]), "P=3 entries"),
        (lambda: identifiable_parameters(np.eye(3), ["a", "b", "a"]), r"unique; repeated: \['a'\]"),
        (lambda: identifiable_parameters(np.eye(3), "abc"), "not a single string"),
        (lambda: identifiable_parameters(np.eye(2), ["a", 2]), "strings"),
        (lambda: IdentifiabilitySettings(zero_atol=-1.0), "zero_atol"),
        (lambda: IdentifiabilitySettings(rank_rtol=0.0), "rank_rtol"),
        (lambda: IdentifiabilitySettings(tie_rtol=1.0), "tie_rtol"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()

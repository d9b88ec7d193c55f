"""Tests of wrenchcal.stats against hand computations, numpy and scipy.stats."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.stats

from wrenchcal.stats import (
    DDOF,
    ErrorSummary,
    distribution_shares,
    error_summary,
    improvement_percent,
    normality_ks,
    one_way_anova,
    pairwise_t_tests,
)


def _summary(mean: float, largest: float, std: float) -> ErrorSummary:
    return ErrorSummary(count=100, mean=mean, max=largest, std=std,
                        mean_percent_of_max=100 * mean / largest)


def _strict_json(result) -> str:
    return json.dumps(result.as_dict(), allow_nan=False)


# --------------------------------------------------------------------------- #
# Error summaries and improvements (Tables 2-4)
# --------------------------------------------------------------------------- #


def test_error_summary_by_hand():
    s = error_summary([1.0, 2.0, 3.0, 4.0])
    assert s.count == 4
    assert s.mean == 2.5
    assert s.max == 4.0
    assert s.std == pytest.approx(math.sqrt(5.0 / 3.0), rel=1e-15)  # ddof=1
    assert s.mean_percent_of_max == pytest.approx(62.5, rel=1e-15)
    assert DDOF == 1


def test_error_summary_matches_numpy():
    e = np.random.default_rng(0).gamma(2.0, 0.1, size=1000)
    s = error_summary(e)
    assert s.mean == pytest.approx(np.mean(e), rel=1e-14)
    assert s.max == np.max(e)
    assert s.std == pytest.approx(np.std(e, ddof=1), rel=1e-14)
    assert s.mean_percent_of_max == pytest.approx(100 * np.mean(e) / np.max(e), rel=1e-14)


def test_error_summary_all_zero_gives_nan_percentage_and_none_in_json():
    s = error_summary([0.0, 0.0, 0.0])
    assert math.isnan(s.mean_percent_of_max)
    assert s.as_dict()["mean_percent_of_max"] is None
    _strict_json(s)


@pytest.mark.parametrize(
    ("before", "after", "expected"),
    [
        # Table 2, whole workspace, force (N): Improvement % row
        ((0.0703, 0.2830, 0.0454), (0.0004, 0.0020, 0.0003), (99.43, 99.29, 99.34)),
        # Table 3, whole workspace and target workspace, position (mm)
        ((8.9135, 20.8437, 2.9138), (0.2860, 0.4748, 0.0418), (96.79, 97.72, 98.57)),
        ((9.0118, 12.2382, 1.6537), (0.2771, 0.3206, 0.0157), (96.93, 97.38, 99.05)),
    ],
)
def test_improvement_reproduces_paper_tables(before, after, expected):
    improvement = improvement_percent(_summary(*before), _summary(*after))
    got = (improvement.mean, improvement.max, improvement.std)
    assert got == pytest.approx(expected, abs=0.005)


def test_paper_mean_percent_of_max_definition():
    # Table 3, whole workspace, before: 100 · 8.9135 / 20.8437 = 42.76
    assert _summary(8.9135, 20.8437, 2.9138).mean_percent_of_max == pytest.approx(42.76, abs=0.005)


def test_improvement_zero_before_is_nan_and_worse_is_negative():
    improvement = improvement_percent(_summary(0.0, 1.0, 0.5), _summary(0.1, 2.0, 0.5))
    assert math.isnan(improvement.mean)
    assert improvement.max == pytest.approx(-100.0)
    assert improvement.std == 0.0
    assert improvement.as_dict() == {"mean": None, "max": pytest.approx(-100.0), "std": 0.0}
    with pytest.raises(TypeError, match="before must be an ErrorSummary"):
        improvement_percent({"mean": 1.0}, _summary(0.1, 2.0, 0.5))  # type: ignore[arg-type]


# --------------------------------------------------------------------------- #
# Distribution shares (§5)
# --------------------------------------------------------------------------- #


def test_distribution_shares_by_hand():
    # mean 5.2; SS = 27.04 + 48·0.04 + 219.04 = 248; std = sqrt(248/49)
    e = np.r_[0.0, np.full(48, 5.0), 20.0]
    shares = distribution_shares(e)
    std = math.sqrt(248.0 / 49.0)
    assert shares.mean == pytest.approx(5.2, rel=1e-15)
    assert shares.std == pytest.approx(std, rel=1e-14)
    assert shares.lower_bound == pytest.approx(5.2 - 2 * std, rel=1e-14)
    assert shares.upper_bound == pytest.approx(5.2 + 2 * std, rel=1e-14)
    assert (shares.below_percent, shares.within_percent, shares.above_percent) == (2.0, 96.0, 2.0)
    assert shares.count == 50 and shares.n_std == 2.0


@pytest.mark.parametrize("n_std", [0.5, 1.0, 2.0, 3.0])
def test_distribution_shares_add_to_100(n_std):
    e = np.random.default_rng(1).lognormal(size=997)
    shares = distribution_shares(e, n_std=n_std)
    total = shares.below_percent + shares.within_percent + shares.above_percent
    assert total == pytest.approx(100.0, abs=1e-12)
    mean, std = e.mean(), e.std(ddof=1)
    assert shares.above_percent == pytest.approx(100 * np.mean(e > mean + n_std * std))


def test_distribution_shares_bounds_are_inclusive():
    shares = distribution_shares([0.0, 2.0, 4.0], n_std=1.0)  # mean 2, std 2: bounds [0, 4]
    assert (shares.lower_bound, shares.upper_bound) == (0.0, 4.0)
    assert (shares.below_percent, shares.within_percent, shares.above_percent) == (0.0, 100.0, 0.0)


# --------------------------------------------------------------------------- #
# Normality
# --------------------------------------------------------------------------- #


def test_normality_statistic_matches_kstest_and_hand_ecdf():
    x = np.random.default_rng(2).normal(3.0, 0.5, size=60)
    result = normality_ks(x)
    reference = scipy.stats.kstest(x, "norm", args=(x.mean(), x.std(ddof=1)))
    assert result.statistic == pytest.approx(reference.statistic, rel=1e-14)
    assert result.pvalue_ks == pytest.approx(reference.pvalue, rel=1e-12)
    cdf = scipy.stats.norm.cdf(np.sort(x), x.mean(), x.std(ddof=1))
    n = x.size
    d_hand = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert result.statistic == pytest.approx(d_hand, rel=1e-12)
    assert result.pvalue_method == "ks" and result.pvalue == result.pvalue_ks
    assert result.pvalue_lilliefors is None and result.n_mc_samples == 0
    assert result.as_dict()["pvalue_lilliefors"] is None
    _strict_json(result)


def test_lilliefors_matches_goodness_of_fit_and_is_seeded():
    x = np.random.default_rng(3).normal(size=80)
    result = normality_ks(x, rng=np.random.default_rng(7), n_mc_samples=499)
    reference = scipy.stats.goodness_of_fit(
        scipy.stats.norm, x, statistic="ks", n_mc_samples=499, random_state=np.random.default_rng(7)
    )
    assert result.pvalue_method == "lilliefors"
    assert result.pvalue == result.pvalue_lilliefors == pytest.approx(reference.pvalue)
    assert result.statistic == pytest.approx(reference.statistic, rel=1e-12)  # same D
    again = normality_ks(x, rng=np.random.default_rng(7), n_mc_samples=499)
    assert again == result
    assert result.n_mc_samples == 499


def test_plain_ks_is_conservative_against_lilliefors():
    """Estimated parameters make the plain KS p-value too large."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = rng.normal(size=50)
        result = normality_ks(x, rng=rng, n_mc_samples=299)
        assert result.pvalue_lilliefors <= result.pvalue_ks


def test_normality_rejects_skewed_and_accepts_normal():
    rng = np.random.default_rng(5)
    skewed = normality_ks(rng.exponential(size=200), rng=rng, n_mc_samples=199)
    assert not skewed.normal and skewed.pvalue < 0.05
    gaussian = normality_ks(rng.normal(size=200), rng=rng, n_mc_samples=199)
    assert gaussian.normal


def test_normality_bad_input():
    with pytest.raises(ValueError, match="samples needs at least 3 values, got 2"):
        normality_ks([1.0, 2.0])
    with pytest.raises(ValueError, match="all equal"):
        normality_ks([1.0, 1.0, 1.0])
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        normality_ks([1.0, 2.0, 4.0], rng=7)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_mc_samples must be an int >= 1"):
        normality_ks([1.0, 2.0, 4.0], rng=np.random.default_rng(0), n_mc_samples=0)
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\)"):
        normality_ks([1.0, 2.0, 4.0], alpha=1.5)


# --------------------------------------------------------------------------- #
# One-way ANOVA
# --------------------------------------------------------------------------- #


def test_anova_by_hand():
    groups = {"a": [1.0, 2.0, 3.0], "b": [4.0, 5.0, 6.0], "c": [7.0, 8.0, 9.0]}
    result = one_way_anova(groups)
    # means 2, 5, 8; grand mean 5; SS_b = 3·(9 + 0 + 9) = 54; SS_w = 3·2 = 6
    assert result.ss_between == pytest.approx(54.0)
    assert result.ss_within == pytest.approx(6.0)
    assert (result.df_between, result.df_within) == (2, 6)
    assert (result.ms_between, result.ms_within) == pytest.approx((27.0, 1.0))
    assert result.f_value == pytest.approx(27.0)
    assert result.f_critical == pytest.approx(scipy.stats.f.ppf(0.95, 2, 6))
    assert result.f_critical == pytest.approx(5.143, abs=1e-3)  # printed F tables
    reference = scipy.stats.f_oneway(*groups.values())
    assert result.f_value == pytest.approx(reference.statistic, rel=1e-12)
    assert result.pvalue == pytest.approx(reference.pvalue, rel=1e-10)
    assert result.reject
    assert result.group_names == ("a", "b", "c")
    assert result.counts == (3, 3, 3) and result.means == pytest.approx((2.0, 5.0, 8.0))
    _strict_json(result)


def test_anova_matches_f_oneway_on_unequal_groups():
    rng = np.random.default_rng(6)
    sizes = [40, 55, 70, 33]
    groups = {f"O{i}": rng.normal(0.3 + 0.001 * i, 0.05, size=n) for i, n in enumerate(sizes)}
    result = one_way_anova(groups, alpha=0.01)
    reference = scipy.stats.f_oneway(*groups.values())
    assert result.f_value == pytest.approx(reference.statistic, rel=1e-10)
    assert result.pvalue == pytest.approx(reference.pvalue, rel=1e-8)
    assert result.f_critical == pytest.approx(scipy.stats.f.ppf(0.99, 3, 194))
    assert result.reject == (result.pvalue < 0.01)


def test_anova_zero_within_variance_gives_inf_and_json_none():
    result = one_way_anova({"a": [1.0, 1.0], "b": [2.0, 2.0]})
    assert math.isinf(result.f_value) and result.pvalue == 0.0 and result.reject
    assert result.as_dict()["f_value"] is None
    _strict_json(result)


def test_anova_bad_input():
    with pytest.raises(ValueError, match="groups needs at least 2 groups, got 1"):
        one_way_anova({"a": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"groups\['b'\] needs at least 2 values, got 0"):
        one_way_anova({"a": [1.0, 2.0], "b": []})
    with pytest.raises(ValueError, match=r"groups\['b'\] has non-finite values at indices \[1\]"):
        one_way_anova({"a": [1.0, 2.0], "b": [1.0, np.nan]})
    with pytest.raises(TypeError, match="groups must be a mapping"):
        one_way_anova([[1.0, 2.0], [3.0, 4.0]])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\)"):
        one_way_anova({"a": [1.0, 2.0], "b": [3.0, 4.0]}, alpha=0.0)


# --------------------------------------------------------------------------- #
# Pairwise t-tests (Table 5)
# --------------------------------------------------------------------------- #


def test_welch_t_test_by_hand():
    a, b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 4.0, 6.0, 8.0])
    result = pairwise_t_tests({"a": a, "b": b})
    (test,) = result.tests
    va, vb = 5.0 / 3.0 / 4.0, 20.0 / 3.0 / 4.0  # s²/n
    t = (2.5 - 5.0) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / 3 + vb**2 / 3)
    assert test.t_stat == pytest.approx(t, rel=1e-12)
    assert test.df == pytest.approx(df, rel=1e-12)
    assert test.pvalue == pytest.approx(2 * scipy.stats.t.sf(abs(t), df), rel=1e-10)
    assert test.t_critical_two_tail == pytest.approx(scipy.stats.t.ppf(0.975, df))
    assert result.n_tests == 1 and result.bonferroni_alpha == 0.05
    assert not test.significant


def test_student_t_test_matches_scipy():
    rng = np.random.default_rng(8)
    groups = {"x": rng.normal(0, 1, 30), "y": rng.normal(0.5, 1, 25)}
    (test,) = pairwise_t_tests(groups, equal_var=True).tests
    reference = scipy.stats.ttest_ind(groups["x"], groups["y"], equal_var=True)
    assert test.t_stat == pytest.approx(reference.statistic, rel=1e-12)
    assert test.pvalue == pytest.approx(reference.pvalue, rel=1e-10)
    assert test.df == 53.0


def test_table5_like_bonferroni():
    """Three groups, all pairs: target p-value α/3 = 0.0167, t_crit ≈ 1.96."""
    rng = np.random.default_rng(9)
    groups = {
        "O1": rng.normal(0.2771, 0.0157, 39900),
        "O2": rng.normal(0.3527, 0.0231, 39900),
        "O5": rng.normal(0.4318, 0.0320, 39900),
    }
    result = pairwise_t_tests(groups)
    assert result.n_tests == 3
    assert result.bonferroni_alpha == pytest.approx(0.05 / 3)
    assert round(result.bonferroni_alpha, 4) == 0.0167
    pairs = [(t.group_a, t.group_b) for t in result.tests]
    assert pairs == [("O1", "O2"), ("O1", "O5"), ("O2", "O5")]
    for test in result.tests:
        assert test.t_critical_two_tail == pytest.approx(1.96, abs=1e-3)
        assert test.significant and test.t_stat < -test.t_critical_two_tail
    _strict_json(result)
    assert result.as_dict()["tests"][0]["group_a"] == "O1"


def test_bonferroni_decides_against_the_corrected_threshold():
    rng = np.random.default_rng(10)
    base = rng.normal(0.0, 1.0, 50)
    base = (base - base.mean()) / base.std(ddof=1)  # s = 1: a shift d gives t = d / sqrt(2/50)
    shift = 2.2 * math.sqrt(2.0 / 50.0)  # t = 2.2, df = 98: p ≈ 0.030
    groups = {"a": base, "b": base + shift, "c": base + 2.0, "d": base - 2.0}
    result = pairwise_t_tests(groups, pairs=[("a", "b"), ("a", "c"), ("a", "d")], alpha=0.05)
    ab = result.tests[0]
    assert ab.t_stat == pytest.approx(-2.2, rel=1e-12)
    assert 0.05 / 3 < ab.pvalue < 0.05  # significant alone, not after correction
    assert not ab.significant
    assert result.tests[1].significant and result.tests[2].significant


def test_pairwise_bad_input():
    groups = {"a": [1.0, 2.0, 3.0], "b": [2.0, 3.0, 5.0]}
    with pytest.raises(ValueError, match="unknown groups \\['z'\\]"):
        pairwise_t_tests(groups, pairs=[("a", "z")])
    with pytest.raises(ValueError, match="compares a group with itself"):
        pairwise_t_tests(groups, pairs=[("a", "a")])
    with pytest.raises(ValueError, match="is repeated"):
        pairwise_t_tests(groups, pairs=[("a", "b"), ("b", "a")])
    with pytest.raises(ValueError, match="at least one pair"):
        pairwise_t_tests(groups, pairs=[])
    with pytest.raises(ValueError, match="every pair must hold 2 group names"):
        pairwise_t_tests(groups, pairs=[("a", "b", "c")])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="groups needs at least 2 groups"):
        pairwise_t_tests({"a": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"groups\['b'\] needs at least 2 values, got 1"):
        pairwise_t_tests({"a": [1.0, 2.0], "b": [1.0]})


# --------------------------------------------------------------------------- #
# Common input checks
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("function", [error_summary, distribution_shares])
def test_errors_bad_input(function):
    with pytest.raises(ValueError, match="errors needs at least 2 values, got 0"):
        function([])
    with pytest.raises(ValueError, match=r"errors has non-finite values at indices \[1, 2\]"):
        function([1.0, np.inf, np.nan])
    with pytest.raises(ValueError, match=r"errors must have shape \(N,\), got \(2, 2\)"):
        function(np.ones((2, 2)))
    with pytest.raises(ValueError, match="errors must be an array of numbers"):
        function(["a", "b"])


def test_error_summary_rejects_negative_errors():
    with pytest.raises(ValueError, match=r"non-negative magnitudes, .* at indices \[1\]"):
        error_summary([1.0, -0.5, 2.0])


def test_distribution_shares_rejects_bad_n_std():
    with pytest.raises(ValueError, match="n_std must be a finite number > 0"):
        distribution_shares([1.0, 2.0, 3.0], n_std=0.0)


def test_results_are_frozen():
    s = error_summary([1.0, 2.0])
    with pytest.raises(AttributeError):
        s.mean = 0.0  # type: ignore[misc]


def test_paired_t_tests_match_scipy_ttest_rel() -> None:
    import scipy.stats

    from wrenchcal.stats import pairwise_t_tests

    rng = np.random.default_rng(4)
    a = rng.normal(5.0, 1.0, 12)
    b = a + rng.normal(0.3, 0.2, 12)  # matched: b is a plus a small shift
    result = pairwise_t_tests({"a": a, "b": b}, paired=True)
    expected = scipy.stats.ttest_rel(a, b)
    (test,) = result.tests
    assert test.t_stat == pytest.approx(expected.statistic) and test.pvalue == pytest.approx(expected.pvalue)
    assert test.df == 11
    # unpaired, the same shift is lost in the spread between robots
    assert pairwise_t_tests({"a": a, "b": b}).tests[0].pvalue > test.pvalue
    with pytest.raises(ValueError, match="differ in size"):
        pairwise_t_tests({"a": a, "b": b[:5]}, paired=True)

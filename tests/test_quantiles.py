"""wrenchcal.quantiles against scipy.stats: the χ² and Student t quantiles calibrate uses."""

from __future__ import annotations

import math

import pytest
import scipy.special
import scipy.stats

from wrenchcal.quantiles import chi2_quantile, regularised_beta, regularised_gamma, student_t_quantile

PROBABILITIES = (1e-6, 0.01, 0.25, 0.5, 0.9, 0.975, 0.999, 0.999999)
DEGREES = (1, 2, 3, 6, 7, 10, 50, 333, 5000)


@pytest.mark.parametrize("dof", DEGREES)
def test_chi2_quantile_is_scipys(dof):
    for p in PROBABILITIES:
        assert chi2_quantile(p, dof) == pytest.approx(scipy.stats.chi2.ppf(p, dof), rel=1e-9)


@pytest.mark.parametrize("dof", DEGREES + (2.5, 1e5))
def test_student_t_quantile_is_scipys_and_odd(dof):
    for p in PROBABILITIES:
        value = student_t_quantile(p, dof)
        assert value == pytest.approx(scipy.stats.t.ppf(p, dof), rel=1e-9, abs=1e-12)
        assert student_t_quantile(1.0 - p, dof) == pytest.approx(-value, rel=1e-12, abs=1e-12)
    assert student_t_quantile(0.5, dof) == 0.0


def test_the_special_functions_are_scipys():
    for a in (0.5, 1.0, 3.0, 25.0, 400.0):
        for x in (0.0, 1e-3, 0.5, a, 2 * a + 10):
            assert regularised_gamma(a, x) == pytest.approx(scipy.special.gammainc(a, x), rel=1e-12, abs=1e-300)
    for a, b in ((0.5, 0.5), (1.0, 3.0), (50.0, 0.5), (2.5, 40.0)):
        for x in (0.0, 1e-4, 0.3, 0.5, 0.9, 1.0):
            assert regularised_beta(x, a, b) == pytest.approx(scipy.special.betainc(a, b, x), rel=1e-12, abs=1e-300)


def test_the_calibration_values():
    """The three quantiles calibrate uses: the outlier threshold 22.46 (χ²₆, 99.9%), the median of χ²₃ and t(0.975)."""
    assert chi2_quantile(0.999, 6) == pytest.approx(22.4577444, rel=1e-8)
    assert chi2_quantile(0.5, 3) == pytest.approx(2.36597388, rel=1e-8)
    assert student_t_quantile(0.975, 300) == pytest.approx(1.96790301, rel=1e-8)
    assert math.isclose(student_t_quantile(0.975, 1), 12.7062047, rel_tol=1e-8)


@pytest.mark.parametrize(("probability", "dof", "match"), [(0.0, 3, "probability"), (1.0, 3, "probability"), (0.5, 0, "degrees of freedom"), (0.5, math.inf, "degrees of freedom")])
def test_bad_arguments_raise(probability, dof, match):
    with pytest.raises(ValueError, match=match):
        chi2_quantile(probability, dof)
    with pytest.raises(ValueError, match=match):
        student_t_quantile(probability, dof)

"""Quantiles of the χ² and Student t distributions, in plain Python.

``calibrate`` needs two χ² quantiles (the outlier threshold and the median of
χ²₃) and one Student t quantile (the 95% intervals). ``scipy.special`` gives
them, but importing it costs about 0.1 s of every ``calibrate`` (it loads
scipy's array-API layer), a tenth of the command without its figures; these
functions compute the same values to about 1e-10 relative (tests compare them
with ``scipy.stats``) from the regularised incomplete gamma and beta functions,
by their series and continued fractions (Abramowitz and Stegun 6.5.29, 6.5.31,
26.5.8; evaluated with the modified Lentz method), and invert the distribution
function by bisection, which cannot fail on a monotone function.
"""

from __future__ import annotations

import math
from typing import Callable

_EPSILON = 1e-16
_TINY = 1e-300
_MAX_TERMS = 100_000


def _check(probability: float, dof: float) -> None:
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must lie in (0, 1), got {probability!r}")
    if not (math.isfinite(dof) and dof > 0.0):
        raise ValueError(f"degrees of freedom must be a finite number > 0, got {dof!r}")


def _continued_fraction(term: Callable[[int], tuple[float, float]], first: float) -> float:
    """``first + a_1/(b_1 + a_2/(b_2 + …))`` with ``term(k) = (a_k, b_k)``, by the modified Lentz method."""
    value = first if first != 0.0 else _TINY
    c, d = value, 0.0
    for k in range(1, _MAX_TERMS):
        a, b = term(k)
        d = b + a * d
        d = 1.0 / (d if d != 0.0 else _TINY)
        c = b + a / c
        c = c if c != 0.0 else _TINY
        step = c * d
        value *= step
        if abs(step - 1.0) < _EPSILON:
            return value
    raise ArithmeticError("continued fraction did not converge")  # pragma: no cover - bounded by the arguments' checks


def regularised_gamma(a: float, x: float) -> float:
    """``P(a, x)``, the regularised lower incomplete gamma function (``a > 0``, ``x >= 0``)."""
    if x <= 0.0:
        return 0.0
    log_prefactor = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:  # the series, A&S 6.5.29
        term = total = 1.0 / a
        for n in range(1, _MAX_TERMS):
            term *= x / (a + n)
            total += term
            if term < total * _EPSILON:
                break
        return min(1.0, total * math.exp(log_prefactor))
    # Q(a, x) by its continued fraction, A&S 6.5.31 (even form)
    fraction = _continued_fraction(lambda k: (-k * (k - a), x + 2.0 * k + 1.0 - a), x + 1.0 - a)
    return max(0.0, 1.0 - math.exp(log_prefactor) / fraction)


def regularised_beta(x: float, a: float, b: float) -> float:
    """``I_x(a, b)``, the regularised incomplete beta function (``0 <= x <= 1``, ``a, b > 0``)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    if x > (a + 1.0) / (a + b + 2.0):  # the fraction converges fast below this point
        return 1.0 - regularised_beta(1.0 - x, b, a)
    log_prefactor = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)

    def term(k: int) -> tuple[float, float]:  # A&S 26.5.8
        m = k // 2
        if k % 2:
            return -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1.0)), 1.0
        return m * (b - m) * x / ((a + 2 * m - 1.0) * (a + 2 * m)), 1.0

    return math.exp(log_prefactor) / (a * _continued_fraction(term, 1.0))


def _bisect(distribution: Callable[[float], float], probability: float, upper: float) -> float:
    """The ``x >= 0`` with ``distribution(x) = probability`` for a non-decreasing ``distribution`` from 0."""
    lower = 0.0
    while distribution(upper) < probability:
        lower, upper = upper, 2.0 * upper
    for _ in range(200):  # halves the bracket down to adjacent floats
        middle = 0.5 * (lower + upper)
        if not lower < middle < upper:
            break
        if distribution(middle) < probability:
            lower = middle
        else:
            upper = middle
    return 0.5 * (lower + upper)


def chi2_quantile(probability: float, dof: float) -> float:
    """Quantile of the χ² distribution with ``dof`` degrees of freedom (``scipy.stats.chi2.ppf``)."""
    _check(probability, dof)
    return _bisect(lambda x: regularised_gamma(0.5 * dof, 0.5 * x), probability, max(1.0, dof))


def student_t_quantile(probability: float, dof: float) -> float:
    """Quantile of Student's t distribution with ``dof`` degrees of freedom (``scipy.stats.t.ppf``)."""
    _check(probability, dof)
    if probability < 0.5:
        return -student_t_quantile(1.0 - probability, dof)
    if probability == 0.5:
        return 0.0
    # P(T <= t) = 1 - I_{dof/(dof + t²)}(dof/2, 1/2) / 2 for t >= 0
    return _bisect(lambda t: 1.0 - 0.5 * regularised_beta(dof / (dof + t * t), 0.5 * dof, 0.5), probability, 2.0)

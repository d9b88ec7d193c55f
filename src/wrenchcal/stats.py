r"""Statistics of the validation after calibration (paper §4.3, §5, Tables 2–5).

Error summaries (Tables 2–4)
----------------------------
For composite errors ``e_i >= 0`` (e.g. ``sqrt(E_x² + E_y² + E_z²)`` of §4.3),
``i = 1 … N``:

* ``mean = (1/N) Σ e_i``, ``max = max_i e_i``;
* ``std = sqrt(Σ (e_i − mean)² / (N − 1))`` — the paper's "STD", taken as the
  sample standard deviation (``ddof=1``) everywhere in this module;
* ``mean % w.r.t. max = 100 · mean / max``;
* improvement (Tables 2–3) per statistic ``s``:
  ``100 · (s_before − s_after) / s_before``.

Distribution shares (§5 text)
-----------------------------
With bounds ``mean ± n_std · std`` (``n_std = 2`` in the paper) the shares in
percent of ``e < lower``, ``lower <= e <= upper`` and ``e > upper``; they add
to 100.

Normality (§5: "a Kolmogorov–Smirnov test")
-------------------------------------------
The statistic is ``D = sup_x |F_N(x) − Φ((x − mean)/std)|`` with the sample's
mean and ``std`` (``ddof=1``). Its plain KS p-value (``scipy.stats.kstest``)
assumes a normal fixed in advance; with the parameters estimated from the same
data ``D`` is stochastically smaller, so that p-value is too large (the test
too lenient). The Lilliefors-corrected p-value is computed by Monte Carlo with
``scipy.stats.goodness_of_fit(norm, statistic='ks')`` (which refits mean and
``ddof=1`` std to every simulated sample, giving the same ``D``); it is the one
reported as ``pvalue`` whenever a generator is given.

One-way ANOVA (§5)
------------------
Groups ``g = 1 … G`` of sizes ``n_g``, total ``N``, grand mean ``x̄``:
``SS_b = Σ_g n_g (x̄_g − x̄)²``, ``SS_w = Σ_g Σ_i (x_gi − x̄_g)²``,
``df_b = G − 1``, ``df_w = N − G``, ``F = (SS_b/df_b) / (SS_w/df_w)``,
``F_crit = F⁻¹_{df_b, df_w}(1 − α)``, ``p = 1 − F_{df_b, df_w}(F)``; the null
hypothesis (equal means) is rejected when ``F > F_crit``.

Pairwise t-tests with Bonferroni correction (Table 5)
-----------------------------------------------------
For each pair ``(a, b)``: ``t = (x̄_a − x̄_b) / SE``, Welch's
``SE² = s_a²/n_a + s_b²/n_b`` and
``df = SE⁴ / ((s_a²/n_a)²/(n_a − 1) + (s_b²/n_b)²/(n_b − 1))`` (or the pooled
variance and ``df = n_a + n_b − 2`` with ``equal_var=True``), the two-sided
p-value, ``t_crit = t⁻¹_df(1 − α/2)`` (uncorrected α, as Table 5's
"t Critical two-tail"), and significance when ``p < α/m`` for ``m`` tests
(Bonferroni's target p-value of Table 5).

JSON
----
Every result is a frozen dataclass with ``as_dict()``: plain ``int``, ``float``,
``bool``, ``str`` and lists; a non-finite float (inf or NaN, e.g. an
improvement with a zero "before") becomes ``None``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import Field, dataclass, fields
from typing import Any, ClassVar

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "AnovaResult",
    "DistributionShares",
    "ErrorSummary",
    "Improvement",
    "NormalityTest",
    "PairwiseTTests",
    "TTestPair",
    "distribution_shares",
    "error_summary",
    "improvement_percent",
    "normality_ks",
    "one_way_anova",
    "pairwise_t_tests",
]

DDOF = 1
"""Delta degrees of freedom of every standard deviation here (the paper's STD)."""

_MIN_NORMALITY_SAMPLES = 3
"""Smallest sample for which a fitted-normal KS test is not degenerate."""


def _json_value(value: Any) -> Any:
    """Convert a field value to JSON-friendly Python (non-finite floats -> None)."""
    if isinstance(value, _AsDict):
        return value.as_dict()
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (tuple, list)):
        return [_json_value(item) for item in value]
    return value


class _AsDict:
    """Mixin: ``as_dict()`` over the dataclass fields."""

    #: Set by ``@dataclass`` on each subclass; declared so that ``fields(self)`` type-checks.
    __dataclass_fields__: ClassVar[dict[str, Field[Any]]]

    def as_dict(self) -> dict[str, Any]:
        """Fields as JSON-friendly values; inf and NaN become None."""
        items = fields(self)
        return {f.name: _json_value(getattr(self, f.name)) for f in items}


# --------------------------------------------------------------------------- #
# Validation
# --------------------------------------------------------------------------- #


def _check_sample(name: str, values: ArrayLike, minimum: int) -> NDArray[np.float64]:
    """Finite 1-D float array of at least ``minimum`` values."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers: {error}") from None
    if array.ndim != 1:
        raise ValueError(f"{name} must have shape (N,), got {array.shape}")
    if array.size < minimum:
        raise ValueError(f"{name} needs at least {minimum} values, got {array.size}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"{name} has non-finite values at indices {bad[:10].tolist()}")
    return array


def _check_alpha(alpha: float) -> float:
    if not (isinstance(alpha, (int, float)) and 0.0 < alpha < 1.0):
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    return float(alpha)


def _check_groups(
    groups: Mapping[str, ArrayLike], minimum_groups: int
) -> dict[str, NDArray[np.float64]]:
    if not isinstance(groups, Mapping):
        raise TypeError(f"groups must be a mapping name -> values, got {type(groups).__name__}")
    if len(groups) < minimum_groups:
        raise ValueError(f"groups needs at least {minimum_groups} groups, got {len(groups)}")
    checked = {}
    for name, values in groups.items():
        if not isinstance(name, str):
            raise TypeError(f"group names must be str, got {name!r}")
        checked[name] = _check_sample(f"groups[{name!r}]", values, minimum=2)
    return checked


def _percent(numerator: float, denominator: float) -> float:
    """``100 · numerator / denominator``; NaN when the denominator is 0."""
    return 100.0 * numerator / denominator if denominator != 0.0 else math.nan


# --------------------------------------------------------------------------- #
# Tables 2-4: error summaries
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class ErrorSummary(_AsDict):
    """Summary of composite errors (a row of Tables 2–4).

    Attributes
    ----------
    count : int
        Number of errors N.
    mean : float
        Mean error (units of the errors).
    max : float
        Largest error.
    std : float
        Sample standard deviation, ``ddof=1``.
    mean_percent_of_max : float
        ``100 · mean / max`` (%); NaN when ``max == 0``.
    """

    count: int
    mean: float
    max: float
    std: float
    mean_percent_of_max: float


def error_summary(errors: ArrayLike) -> ErrorSummary:
    """Mean, max, std (``ddof=1``) and mean % w.r.t. max of composite errors.

    Parameters
    ----------
    errors : array_like, shape (N,)
        Non-negative error magnitudes (e.g. mm or N), ``N >= 2``.

    Returns
    -------
    ErrorSummary

    Raises
    ------
    ValueError
        If ``errors`` is not 1-D, has fewer than 2 values, a non-finite or a
        negative value.
    """
    e = _check_sample("errors", errors, minimum=2)
    negative = np.flatnonzero(e < 0)
    if negative.size:
        raise ValueError(
            f"errors must be non-negative magnitudes, got negative values at indices "
            f"{negative[:10].tolist()}"
        )
    mean, largest = float(e.mean()), float(e.max())
    return ErrorSummary(
        count=int(e.size),
        mean=mean,
        max=largest,
        std=float(e.std(ddof=DDOF)),
        mean_percent_of_max=_percent(mean, largest),
    )


@dataclass(frozen=True)
class Improvement(_AsDict):
    """Improvement in percent per statistic (the "Improvement %" rows).

    Attributes
    ----------
    mean, max, std : float
        ``100 · (before − after) / before`` (%) of that statistic; NaN when
        ``before`` is 0, negative when the statistic got worse.
    """

    mean: float
    max: float
    std: float


def improvement_percent(before: ErrorSummary, after: ErrorSummary) -> Improvement:
    """Improvement of mean, max and std from ``before`` to ``after`` (Tables 2–3).

    Parameters
    ----------
    before, after : ErrorSummary
        Summaries before and after calibration (same units).

    Returns
    -------
    Improvement
    """
    for name, value in (("before", before), ("after", after)):
        if not isinstance(value, ErrorSummary):
            raise TypeError(f"{name} must be an ErrorSummary, got {type(value).__name__}")
    return Improvement(
        mean=_percent(before.mean - after.mean, before.mean),
        max=_percent(before.max - after.max, before.max),
        std=_percent(before.std - after.std, before.std),
    )


# --------------------------------------------------------------------------- #
# §5: shares below / within / above mean ± 2 std
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class DistributionShares(_AsDict):
    """Shares of errors around ``mean ± n_std · std``.

    Attributes
    ----------
    count : int
        Number of values.
    mean, std : float
        Sample mean and ``ddof=1`` standard deviation.
    n_std : float
        Half-width of the band in standard deviations.
    lower_bound, upper_bound : float
        ``mean − n_std·std`` and ``mean + n_std·std``.
    below_percent : float
        Share (%) strictly below ``lower_bound``.
    within_percent : float
        Share (%) in ``[lower_bound, upper_bound]`` (inclusive).
    above_percent : float
        Share (%) strictly above ``upper_bound``.
    """

    count: int
    mean: float
    std: float
    n_std: float
    lower_bound: float
    upper_bound: float
    below_percent: float
    within_percent: float
    above_percent: float


def distribution_shares(errors: ArrayLike, n_std: float = 2.0) -> DistributionShares:
    """Shares (%) below, within and above ``mean ± n_std · std`` (paper §5).

    Parameters
    ----------
    errors : array_like, shape (N,)
        Values, ``N >= 2``, finite.
    n_std : float, optional
        Half-width of the band in standard deviations (> 0); the paper uses 2.

    Returns
    -------
    DistributionShares
    """
    e = _check_sample("errors", errors, minimum=2)
    if not (isinstance(n_std, (int, float)) and math.isfinite(n_std) and n_std > 0):
        raise ValueError(f"n_std must be a finite number > 0, got {n_std!r}")
    mean, std = float(e.mean()), float(e.std(ddof=DDOF))
    lower, upper = mean - n_std * std, mean + n_std * std
    below = int(np.count_nonzero(e < lower))
    above = int(np.count_nonzero(e > upper))
    return DistributionShares(
        count=int(e.size),
        mean=mean,
        std=std,
        n_std=float(n_std),
        lower_bound=lower,
        upper_bound=upper,
        below_percent=_percent(below, e.size),
        within_percent=_percent(e.size - below - above, e.size),
        above_percent=_percent(above, e.size),
    )


# --------------------------------------------------------------------------- #
# §5: normality
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class NormalityTest(_AsDict):
    """Kolmogorov–Smirnov test against a normal fitted to the sample.

    Attributes
    ----------
    count : int
        Sample size.
    mean, std : float
        Fitted normal: sample mean and ``ddof=1`` standard deviation.
    statistic : float
        KS statistic ``D``.
    pvalue_ks : float
        Plain KS p-value (normal taken as known): conservative, too large.
    pvalue_lilliefors : float or None
        Monte Carlo Lilliefors p-value; None when no generator was given.
    pvalue : float
        The reported p-value: ``pvalue_lilliefors`` if computed, else
        ``pvalue_ks``.
    pvalue_method : str
        'lilliefors' or 'ks', naming ``pvalue``.
    n_mc_samples : int
        Monte Carlo samples behind ``pvalue_lilliefors`` (0 when not computed);
        its resolution is ``1/(n_mc_samples + 1)``.
    alpha : float
        Significance level.
    normal : bool
        ``pvalue >= alpha``: normality is not rejected.
    """

    count: int
    mean: float
    std: float
    statistic: float
    pvalue_ks: float
    pvalue_lilliefors: float | None
    pvalue: float
    pvalue_method: str
    n_mc_samples: int
    alpha: float
    normal: bool


def normality_ks(
    samples: ArrayLike,
    *,
    alpha: float = 0.05,
    rng: np.random.Generator | None = None,
    n_mc_samples: int = 999,
) -> NormalityTest:
    """Kolmogorov–Smirnov normality test with the Lilliefors correction.

    Parameters
    ----------
    samples : array_like, shape (N,)
        Values, ``N >= 3``, finite, not all equal.
    alpha : float, optional
        Significance level in (0, 1).
    rng : numpy.random.Generator, optional
        Source of the Monte Carlo samples of the Lilliefors p-value. None:
        only the plain (conservative) KS p-value is computed and reported.
    n_mc_samples : int, optional
        Monte Carlo samples (>= 1). The cost is ``n_mc_samples · N`` normal
        draws and as many sorts (about 8 s for N = 40 000 and 999 samples).

    Returns
    -------
    NormalityTest
    """
    x = _check_sample("samples", samples, minimum=_MIN_NORMALITY_SAMPLES)
    alpha = _check_alpha(alpha)
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    is_int = isinstance(n_mc_samples, (int, np.integer)) and not isinstance(n_mc_samples, bool)
    if not is_int or n_mc_samples < 1:
        raise ValueError(f"n_mc_samples must be an int >= 1, got {n_mc_samples!r}")
    mean, std = float(x.mean()), float(x.std(ddof=DDOF))
    if std == 0.0:
        raise ValueError("samples are all equal: the fitted normal has zero std")
    plain = scipy.stats.kstest(x, "norm", args=(mean, std))
    lilliefors = None
    if rng is not None:
        lilliefors = float(
            scipy.stats.goodness_of_fit(
                scipy.stats.norm,
                x,
                statistic="ks",
                n_mc_samples=int(n_mc_samples),
                random_state=rng,
            ).pvalue
        )
    pvalue = float(plain.pvalue) if lilliefors is None else lilliefors
    return NormalityTest(
        count=int(x.size),
        mean=mean,
        std=std,
        statistic=float(plain.statistic),
        pvalue_ks=float(plain.pvalue),
        pvalue_lilliefors=lilliefors,
        pvalue=pvalue,
        pvalue_method="ks" if lilliefors is None else "lilliefors",
        n_mc_samples=0 if lilliefors is None else int(n_mc_samples),
        alpha=alpha,
        normal=bool(pvalue >= alpha),
    )


# --------------------------------------------------------------------------- #
# §5: one-way ANOVA
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class AnovaResult(_AsDict):
    """One-way analysis of variance.

    Attributes
    ----------
    group_names : tuple of str
        Groups in input order.
    counts : tuple of int
        Size of every group.
    means : tuple of float
        Mean of every group.
    ss_between, ss_within : float
        Sums of squares between and within groups.
    df_between, df_within : int
        ``G − 1`` and ``N − G``.
    ms_between, ms_within : float
        Mean squares ``SS/df``.
    f_value : float
        ``ms_between / ms_within`` (inf when ``ms_within == 0 < ms_between``,
        NaN when both are 0).
    f_critical : float
        ``F`` quantile at ``1 − alpha``.
    pvalue : float
        ``P(F_{df_b, df_w} > f_value)``.
    alpha : float
        Significance level.
    reject : bool
        ``f_value > f_critical``: the group means differ.
    """

    group_names: tuple[str, ...]
    counts: tuple[int, ...]
    means: tuple[float, ...]
    ss_between: float
    ss_within: float
    df_between: int
    df_within: int
    ms_between: float
    ms_within: float
    f_value: float
    f_critical: float
    pvalue: float
    alpha: float
    reject: bool


def one_way_anova(groups: Mapping[str, ArrayLike], alpha: float = 0.05) -> AnovaResult:
    """One-way ANOVA of the groups (e.g. errors per observability index, §5).

    Parameters
    ----------
    groups : mapping of str to array_like, shape (n_g,)
        At least 2 groups of at least 2 finite values each.
    alpha : float, optional
        Significance level in (0, 1).

    Returns
    -------
    AnovaResult
        Agrees with ``scipy.stats.f_oneway`` on ``f_value`` and ``pvalue``.
    """
    checked = _check_groups(groups, minimum_groups=2)
    alpha = _check_alpha(alpha)
    values = list(checked.values())
    counts = np.array([v.size for v in values])
    means = np.array([v.mean() for v in values])
    grand_mean = np.concatenate(values).mean()
    ss_between = float(np.sum(counts * (means - grand_mean) ** 2))
    ss_within = float(sum(np.sum((v - v.mean()) ** 2) for v in values))
    df_between = len(values) - 1
    df_within = int(counts.sum()) - len(values)
    ms_between, ms_within = ss_between / df_between, ss_within / df_within
    with np.errstate(divide="ignore", invalid="ignore"):
        f_value = float(np.float64(ms_between) / np.float64(ms_within))
    f_critical = float(scipy.stats.f.ppf(1.0 - alpha, df_between, df_within))
    return AnovaResult(
        group_names=tuple(checked),
        counts=tuple(int(c) for c in counts),
        means=tuple(float(m) for m in means),
        ss_between=ss_between,
        ss_within=ss_within,
        df_between=df_between,
        df_within=df_within,
        ms_between=ms_between,
        ms_within=ms_within,
        f_value=f_value,
        f_critical=f_critical,
        pvalue=float(scipy.stats.f.sf(f_value, df_between, df_within)),
        alpha=alpha,
        reject=bool(f_value > f_critical),
    )


# --------------------------------------------------------------------------- #
# Table 5: pairwise t-tests with Bonferroni correction
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class TTestPair(_AsDict):
    """One two-sample t-test of Table 5.

    Attributes
    ----------
    group_a, group_b : str
        Compared groups; ``t_stat > 0`` when ``mean(a) > mean(b)``.
    t_stat : float
        t statistic.
    df : float
        Degrees of freedom (Welch–Satterthwaite, non-integer, unless
        ``equal_var``).
    t_critical_two_tail : float
        ``t⁻¹_df(1 − alpha/2)``, with the uncorrected ``alpha``.
    pvalue : float
        Two-sided p-value.
    significant : bool
        ``pvalue < bonferroni_alpha``.
    """

    group_a: str
    group_b: str
    t_stat: float
    df: float
    t_critical_two_tail: float
    pvalue: float
    significant: bool


@dataclass(frozen=True)
class PairwiseTTests(_AsDict):
    """Pairwise t-tests with Bonferroni's correction.

    Attributes
    ----------
    alpha : float
        Family-wise significance level.
    n_tests : int
        Number of tests ``m``.
    bonferroni_alpha : float
        Target p-value ``alpha / m``.
    equal_var : bool
        Pooled-variance (Student) tests when True, Welch's otherwise.
    tests : tuple of TTestPair
        One entry per pair, in the order of the pairs.
    """

    alpha: float
    n_tests: int
    bonferroni_alpha: float
    equal_var: bool
    tests: tuple[TTestPair, ...]


def pairwise_t_tests(
    groups: Mapping[str, ArrayLike],
    pairs: Sequence[tuple[str, str]] | None = None,
    alpha: float = 0.05,
    equal_var: bool = False,
    paired: bool = False,
) -> PairwiseTTests:
    """Two-sample t-tests between pairs of groups, Bonferroni-corrected (Table 5).

    With ``paired`` the groups are matched samples (the same simulated robots
    under each index): ``scipy.stats.ttest_rel``, ``n − 1`` degrees of freedom.

    Parameters
    ----------
    groups : mapping of str to array_like, shape (n_g,)
        At least 2 groups of at least 2 finite values each.
    pairs : sequence of (str, str), optional
        Pairs to test; None: every pair in the order of ``groups``.
    alpha : float, optional
        Family-wise significance level in (0, 1).
    equal_var : bool, optional
        False (default): Welch's test; True: Student's pooled-variance test.

    Returns
    -------
    PairwiseTTests
    """
    checked = _check_groups(groups, minimum_groups=2)
    alpha = _check_alpha(alpha)
    if pairs is None:
        pairs = list(itertools.combinations(checked, 2))
    pair_list = [tuple(pair) for pair in pairs]
    if not pair_list:
        raise ValueError("pairs must hold at least one pair")
    seen: set[frozenset[str]] = set()
    for pair in pair_list:
        if len(pair) != 2:
            raise ValueError(f"every pair must hold 2 group names, got {pair!r}")
        unknown = [name for name in pair if name not in checked]
        if unknown:
            raise ValueError(
                f"pair {pair!r} names unknown groups {unknown}; known: {list(checked)}"
            )
        if pair[0] == pair[1]:
            raise ValueError(f"pair {pair!r} compares a group with itself")
        if frozenset(pair) in seen:
            raise ValueError(f"pair {pair!r} is repeated")
        seen.add(frozenset(pair))
    bonferroni_alpha = alpha / len(pair_list)
    tests = []
    for name_a, name_b in pair_list:
        if paired:
            if checked[name_a].shape != checked[name_b].shape:
                raise ValueError(f"paired groups {name_a!r} and {name_b!r} differ in size")
            result = scipy.stats.ttest_rel(checked[name_a], checked[name_b])
        else:
            result = scipy.stats.ttest_ind(checked[name_a], checked[name_b], equal_var=bool(equal_var))
        df = float(result.df)
        pvalue = float(result.pvalue)
        tests.append(
            TTestPair(
                group_a=name_a,
                group_b=name_b,
                t_stat=float(result.statistic),
                df=df,
                t_critical_two_tail=float(scipy.stats.t.ppf(1.0 - alpha / 2.0, df)),
                pvalue=pvalue,
                significant=bool(pvalue < bonferroni_alpha),
            )
        )
    return PairwiseTTests(
        alpha=alpha,
        n_tests=len(pair_list),
        bonferroni_alpha=bonferroni_alpha,
        equal_var=bool(equal_var),
        tests=tuple(tests),
    )

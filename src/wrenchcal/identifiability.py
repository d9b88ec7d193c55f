r"""Identifiable parameter set of an identification Jacobian (paper §4.1).

The rank :math:`r_J` of the identification Jacobian :math:`J` (``rows x P``,
paper Eqs. 23-24) is the number of identifiable parameters; the other
:math:`P - r_J` columns must be removed before the least-squares step
(paper Eq. 26).  The paper's algorithm, implemented by
:func:`identifiable_parameters`, is

1. remove the zero columns: the parameter has no effect on the wrench
   (reason ``"no effect"``);
2. compute the condition number :math:`c_J` of the column-scaled remainder
   (paper Eq. 27, :math:`J_{\text{scal}} = J\,\mathrm{diag}(D)^{-1}`, every
   column of unit norm);
3. remove, one at a time, each column; among the removals that keep the rank,
   the one giving the smallest condition number is made definitive
   (reason ``"redundant"``);
4. repeat from 2. until the number of columns equals the rank.

Numerical decisions (fields of :class:`IdentifiabilitySettings`):

* **Zero column**: :math:`\|J_j\| \le \texttt{zero\_atol}\,\max_k \|J_k\|`.
  This is the only step that depends on the units of the columns: everything
  after it works on unit-norm columns and is invariant to column scaling.
* **Rank**: the number of singular values of :math:`J_{\text{scal}}` above
  :math:`\tau = \texttt{rank\_rtol}\,\sigma_1`, with :math:`\sigma_1` the largest
  singular value of the scaled matrix of all non-zero columns; the same
  absolute threshold :math:`\tau` is used for every trial removal.
* **Condition number** of a ``k``-column matrix: :math:`\sigma_1/\sigma_k` if it
  has full column rank, ``inf`` otherwise (also when it has fewer rows than
  columns).  While the matrix is still rank-deficient every trial removal
  leaves it rank-deficient, so step 3 compares the condition number of its
  rank-:math:`r_J` part, :math:`\sigma_1/\sigma_{r_J}` (at the last removal
  this is the ordinary condition number).  The reported condition numbers
  (:attr:`Elimination.condition_after`, ``condition_before``) are the ordinary
  ones and therefore ``inf`` while rank-deficient.
* **Ties** (trial values within ``tie_rtol``, e.g. two identical columns): the
  column with the highest index is removed, so the parameter listed first is
  kept.

Speed: :math:`J` may be tall (240,000 x 49).  With one QR factorisation
:math:`J = Q R` (``Q`` with orthonormal columns, ``R`` of shape
``min(rows, P) x P``) every column subset satisfies :math:`J_{:,S} = Q R_{:,S}`,
so :math:`J_{:,S}` and :math:`R_{:,S}` have the same singular values, and the
column norms of :math:`J` are those of :math:`R`.  All trial removals are SVDs
of small ``P x |S|`` matrices.  Householder QR is backward stable column by
column, so scaling the columns of :math:`R` is equivalent to factorising the
scaled :math:`J`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wrenchcal.scaling import DEFAULT_RANK_RTOL, DEFAULT_ZERO_ATOL, numerical_rank, scale_columns, singular_values

__all__ = [
    "REASON_NO_EFFECT",
    "REASON_REDUNDANT",
    "Elimination",
    "IdentifiabilityResult",
    "IdentifiabilitySettings",
    "identifiable_parameters",
]

REASON_NO_EFFECT: Final[str] = "no effect"
"""Elimination reason of a zero column (step 1)."""

REASON_REDUNDANT: Final[str] = "redundant"
"""Elimination reason of a column removed without loss of rank (step 3)."""


@dataclass(frozen=True)
class IdentifiabilitySettings:
    """Tolerances of :func:`identifiable_parameters`.

    Attributes
    ----------
    zero_atol : float
        A column is zero when its norm is at most ``zero_atol`` times the largest
        column norm (dimensionless, in [0, 1)).  Raise it for finite-difference
        Jacobians, whose zero columns hold truncation noise.
    rank_rtol : float
        Singular values of the scaled Jacobian at most ``rank_rtol * sigma_1``
        count as zero when computing the rank (dimensionless, in (0, 1)).
    tie_rtol : float
        Trial condition numbers within this relative distance of the best are
        tied; the tied column with the highest index is removed (in [0, 1)).
    """

    zero_atol: float = DEFAULT_ZERO_ATOL
    rank_rtol: float = DEFAULT_RANK_RTOL
    tie_rtol: float = 1e-9

    def __post_init__(self) -> None:
        if not 0.0 <= self.zero_atol < 1.0:
            raise ValueError(f"zero_atol must be in [0, 1); got {self.zero_atol}")
        if not 0.0 < self.rank_rtol < 1.0:
            raise ValueError(f"rank_rtol must be in (0, 1); got {self.rank_rtol}")
        if not 0.0 <= self.tie_rtol < 1.0:
            raise ValueError(f"tie_rtol must be in [0, 1); got {self.tie_rtol}")


@dataclass(frozen=True)
class Elimination:
    """One removed column.

    Attributes
    ----------
    name : str
        Parameter name.
    index : int
        Column index in the input Jacobian.
    reason : str
        :data:`REASON_NO_EFFECT` or :data:`REASON_REDUNDANT`.
    condition_after : float
        Condition number of the scaled Jacobian of the columns still kept after
        this removal (dimensionless); ``inf`` while it is rank-deficient.
    """

    name: str
    index: int
    reason: str
    condition_after: float


@dataclass(frozen=True)
class IdentifiabilityResult:
    """Outcome of :func:`identifiable_parameters`.

    Attributes
    ----------
    identifiable : tuple of int
        Column indices of the identifiable parameters, increasing.
    identifiable_names : tuple of str
        Their names, in the same order.
    eliminated : tuple of Elimination
        Removed columns in removal order: the zero columns first (by index),
        then the redundant ones.
    rank : int
        Numerical rank of the Jacobian, equal to ``len(identifiable)``.
    condition_before : float
        Condition number of the scaled Jacobian of all non-zero columns
        (dimensionless); ``inf`` if it is rank-deficient.  A JSON writer must
        convert ``inf`` itself.
    condition_after : float
        Condition number of the scaled Jacobian of the identifiable columns.
    singular_values : numpy.ndarray, shape (rank,)
        Singular values of that scaled Jacobian, decreasing (dimensionless:
        every scaled column has unit norm).
    scale : numpy.ndarray, shape (P,)
        Column scales ``D_j`` of paper Eq. 27 (column norms of the input, in its
        units; 1 for zero columns).  ``jacobian[:, identifiable] /
        scale[identifiable]`` is the scaled identification Jacobian.
    """

    identifiable: tuple[int, ...]
    identifiable_names: tuple[str, ...]
    eliminated: tuple[Elimination, ...]
    rank: int
    condition_before: float
    condition_after: float
    singular_values: NDArray[np.float64] = field(repr=False)
    scale: NDArray[np.float64] = field(repr=False)

    @property
    def eliminated_names(self) -> tuple[str, ...]:
        """Names of the removed parameters, in removal order."""
        return tuple(e.name for e in self.eliminated)

    @property
    def status(self) -> str:
        """``"ok"``: an analysis whose rank is ambiguous raises instead."""
        return "ok"

    @property
    def success(self) -> bool:
        """Always True (see :attr:`status`)."""
        return True

    @property
    def message(self) -> str:
        """One line: how many parameters are identifiable, and the scaled condition number."""
        total = len(self.identifiable) + len(self.eliminated)
        return f"{self.rank} of {total} parameters identifiable; condition number of the scaled Jacobian {self.condition_after:.4g}"

    def as_dict(self, why: Mapping[str, str] | None = None) -> dict[str, Any]:
        """JSON-ready (``inf`` as None): ``rank``, ``identifiable``, ``eliminated`` (name, reason,
        condition_after, and ``why[name]`` where given), ``condition_before``, ``condition_after``,
        ``singular_values`` — the keys of ``wrenchcal identifiability --json`` after robot,
        configurations and parameters."""
        why = why or {}

        def finite(value: float) -> float | None:
            return value if np.isfinite(value) else None

        return {
            "rank": self.rank,
            "identifiable": list(self.identifiable_names),
            "eliminated": [
                {"name": e.name, "reason": e.reason, "condition_after": finite(e.condition_after)} | ({"why": why[e.name]} if e.name in why else {})
                for e in self.eliminated
            ],
            "condition_before": finite(self.condition_before),
            "condition_after": finite(self.condition_after),
            "singular_values": [float(v) for v in self.singular_values],
        }


def _check_jacobian(jacobian: ArrayLike) -> NDArray[np.float64]:
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2:
        raise ValueError(f"jacobian must have shape (rows, P); got shape {jac.shape}")
    if jac.shape[0] == 0 or jac.shape[1] == 0:
        raise ValueError(f"jacobian must have at least one row and one column; got shape {jac.shape}")
    if not np.all(np.isfinite(jac)):
        raise ValueError("jacobian must be finite; it contains NaN or inf")
    return jac


def _check_names(names: Sequence[str] | None, n_params: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"p{j}" for j in range(n_params))
    if isinstance(names, str):
        raise ValueError("names must be a sequence of strings, not a single string")
    out = tuple(names)
    if len(out) != n_params:
        raise ValueError(f"names must have P={n_params} entries (one per column); got {len(out)}")
    if not all(isinstance(name, str) for name in out):
        raise ValueError("names must all be strings")
    if len(set(out)) != len(out):
        duplicates = sorted({name for name in out if out.count(name) > 1})
        raise ValueError(f"names must be unique; repeated: {duplicates}")
    return out


def _condition(sigma: NDArray[np.float64], n_columns: int, threshold: float) -> float:
    """Condition number ``sigma_1 / sigma_k`` of a ``k``-column matrix, inf if rank < k."""
    if sigma.shape[0] < n_columns or sigma[n_columns - 1] <= threshold:
        return float("inf")
    return float(sigma[0] / sigma[n_columns - 1])


def identifiable_parameters(
    jacobian: ArrayLike,
    names: Sequence[str] | None = None,
    *,
    settings: IdentifiabilitySettings = IdentifiabilitySettings(),
) -> IdentifiabilityResult:
    """Find the identifiable parameters of an identification Jacobian (paper §4.1).

    Parameters
    ----------
    jacobian : array_like, shape (rows, P)
        Identification Jacobian of the wrench with respect to all ``P``
        parameters, stacked over configurations (paper Eq. 23), unscaled (in
        N or N·m per unit of each parameter).  The result does not depend on
        the columns' units: it is invariant under any column scaling (signs
        included) that keeps every non-zero column above ``zero_atol`` times
        the largest one, the only scale-dependent test.
    names : sequence of str, shape (P,), optional
        Unique parameter names; default ``"p0", "p1", ...``.
    settings : IdentifiabilitySettings, optional
        Tolerances (zero columns, rank, ties).

    Returns
    -------
    IdentifiabilityResult

    Raises
    ------
    ValueError
        If ``jacobian`` is not a finite, non-empty 2-D array, if every column is
        zero, if ``names`` has the wrong length or repeats a name, or if the
        numerical rank is ambiguous (every trial removal would lower the rank:
        the smallest retained singular value is too close to the threshold
        ``rank_rtol * sigma_1``; choose another ``rank_rtol``).
    """
    jac = _check_jacobian(jacobian)
    n_params = jac.shape[1]
    param_names = _check_names(names, n_params)

    # One QR of the (possibly tall) Jacobian; everything below works on R.
    r_factor = np.linalg.qr(jac, mode="r")
    scaled, column = scale_columns(r_factor, settings.zero_atol)  # Eq. 27
    is_zero = column.is_zero
    if np.all(is_zero):
        raise ValueError("jacobian has no non-zero column: no parameter has an effect")
    scale = column.scale

    kept = [int(j) for j in np.flatnonzero(~is_zero)]
    sigma_all = singular_values(scaled[:, kept])
    threshold = settings.rank_rtol * float(sigma_all[0])
    rank = numerical_rank(sigma_all, settings.rank_rtol)
    condition_before = _condition(sigma_all, len(kept), threshold)

    eliminated: list[Elimination] = []
    remaining_zeros = int(np.count_nonzero(is_zero))
    for j in np.flatnonzero(is_zero):
        remaining_zeros -= 1
        after = condition_before if remaining_zeros == 0 else float("inf")
        eliminated.append(Elimination(param_names[j], int(j), REASON_NO_EFFECT, after))

    while len(kept) > rank:
        trial_keys = np.full(len(kept), np.inf)
        trial_sigmas: list[NDArray[np.float64]] = []
        for pos in range(len(kept)):
            subset = kept[:pos] + kept[pos + 1 :]
            sigma = singular_values(scaled[:, subset])
            trial_sigmas.append(sigma)
            if numerical_rank(sigma, settings.rank_rtol, largest=sigma_all[0]) == rank:
                trial_keys[pos] = sigma[0] / sigma[rank - 1]
        best = float(trial_keys.min())
        if not np.isfinite(best):
            raise ValueError(
                f"the numerical rank {rank} is ambiguous: every removal lowers it "
                f"(sigma_{rank}/sigma_1 = {sigma_all[rank - 1] / sigma_all[0]:.3g} is too close to "
                f"rank_rtol = {settings.rank_rtol:g}); choose another rank_rtol"
            )
        tied = np.flatnonzero(trial_keys <= best * (1.0 + settings.tie_rtol))
        pos = int(tied[-1])
        removed = kept.pop(pos)
        after = _condition(trial_sigmas[pos], len(kept), threshold)
        eliminated.append(Elimination(param_names[removed], removed, REASON_REDUNDANT, after))

    sigma_after = singular_values(scaled[:, kept])[:rank]
    return IdentifiabilityResult(
        identifiable=tuple(kept),
        identifiable_names=tuple(param_names[j] for j in kept),
        eliminated=tuple(eliminated),
        rank=rank,
        condition_before=condition_before,
        condition_after=_condition(sigma_after, len(kept), threshold),
        singular_values=sigma_after,
        scale=scale,
    )

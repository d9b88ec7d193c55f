r"""The column scaling of paper Eq. 27 and the numerical rank: one home for both.

The identification Jacobian :math:`J` (``rows x m``, one column per parameter)
mixes units (N per m, N per rad, N·m per kg, ...), so every comparison of its
columns — a rank, a condition number, an observability index, a Gauss–Newton
step — is made on the column-scaled Jacobian of Eq. 27,

.. math::

    J_{\text{scal}} = J \, \mathrm{diag}(D_1, \dots, D_m)^{-1}, \qquad
    D_j = \sqrt{\textstyle\sum_i J_{ij}^2},

whose columns have unit norm; scaled parameter errors map back by
:math:`\Delta = \mathrm{diag}(D)^{-1} \Delta_{\text{scal}}` (Eqs. 27–28). A
column whose norm is negligible (a parameter with no effect on the wrench)
cannot be scaled to unit norm: :func:`column_scale` gives it the scale 1 and
lists it in :attr:`ColumnScale.zero_columns`.

For a pool of ``N`` configurations whose blocks ``(N, r, m)`` are compared by
DETMAX, :func:`pool_block_scale` gives the RMS block norm ``D_j / sqrt(N)``, so
that one typical configuration has scaled columns of unit norm.

The numerical rank (:func:`numerical_rank`) counts the singular values above
``rtol`` times the largest one (or a given reference): a matrix with ``k``
columns is singular when its rank is below ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_RANK_RTOL",
    "DEFAULT_ZERO_ATOL",
    "ColumnScale",
    "check_matrix",
    "column_norms",
    "column_scale",
    "numerical_rank",
    "pool_block_scale",
    "scale_columns",
    "singular_values",
]

DEFAULT_ZERO_ATOL: Final[float] = 1e-8
"""Default threshold on the *normalised* column norm ``||J_j|| / max_k ||J_k||``
below which a column counts as zero.  Analytic Jacobians give exact zeros (or
~1e-16); central finite differences with a step near 1e-6 leave ~1e-10."""

DEFAULT_RANK_RTOL: Final[float] = 1e-9
"""Default relative threshold of :func:`numerical_rank`: singular values at most
``rtol * sigma_1`` of a column-scaled Jacobian count as zero."""


@dataclass(frozen=True)
class ColumnScale:
    """Column scaling of paper Eq. 27.

    Attributes
    ----------
    scale : numpy.ndarray, shape (m,)
        ``D_j``: the Euclidean norm of column ``j`` of the Jacobian (units of the
        Jacobian entries), or 1 for a zero column.  Always strictly positive.
    norms : numpy.ndarray, shape (m,)
        The raw column norms, zero columns included.
    zero_columns : tuple of int
        Indices of the columns whose norm is at most ``zero_atol`` times the
        largest column norm (all columns if the Jacobian is entirely zero).
    """

    scale: NDArray[np.float64]
    norms: NDArray[np.float64]
    zero_columns: tuple[int, ...]

    @property
    def is_zero(self) -> NDArray[np.bool_]:
        """Boolean mask, shape (m,): True for the :attr:`zero_columns`."""
        mask = np.zeros(self.scale.shape[0], dtype=bool)
        mask[list(self.zero_columns)] = True
        return mask

    def apply(self, jacobian: ArrayLike) -> NDArray[np.float64]:
        """Return ``J diag(D)^-1``, the scaled Jacobian (any leading shape).

        Parameters
        ----------
        jacobian : array_like, shape (..., m)
            Jacobian (or stack of Jacobian blocks) whose last axis is the
            parameter axis.

        Returns
        -------
        numpy.ndarray, shape (..., m)
        """
        jac = np.asarray(jacobian, dtype=float)
        if jac.ndim < 1 or jac.shape[-1] != self.scale.shape[0]:
            raise ValueError(
                f"jacobian must have last axis of length m={self.scale.shape[0]}; "
                f"got shape {jac.shape}"
            )
        return jac / self.scale

    def unscale(self, delta_scaled: ArrayLike) -> NDArray[np.float64]:
        """Map scaled parameter errors back, ``Delta = diag(D)^-1 Delta_scal`` (Eq. 27).

        Parameters
        ----------
        delta_scaled : array_like, shape (..., m)

        Returns
        -------
        numpy.ndarray, shape (..., m)
            Parameter errors in the parameters' own units.
        """
        return self.apply(delta_scaled)


def check_matrix(jacobian: ArrayLike, name: str = "jacobian") -> NDArray[np.float64]:
    """Convert ``jacobian`` to a finite float array of shape ``(rows, m)``, ``m >= 1``.

    Raises
    ------
    ValueError
        Naming ``name``, if it is not 2-D, has no column or is not finite.
    """
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2:
        raise ValueError(f"{name} must have shape (rows, m); got shape {jac.shape}")
    if jac.shape[1] == 0:
        raise ValueError(f"{name} must have at least one column; got shape {jac.shape}")
    if not np.all(np.isfinite(jac)):
        raise ValueError(f"{name} must be finite; it contains NaN or inf")
    return jac


def column_norms(jacobian: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean column norms ``sqrt(sum_i J_ij**2)`` (Eq. 27's ``D_j`` before zero columns are set to 1).

    Parameters
    ----------
    jacobian : numpy.ndarray, shape (rows, m)
        Used as given (no validation: for solvers that trust their inputs).

    Returns
    -------
    numpy.ndarray, shape (m,)
        In the units of the Jacobian entries; 0 for a zero column.
    """
    return np.linalg.norm(jacobian, axis=0)


def column_scale(jacobian: ArrayLike, zero_atol: float = DEFAULT_ZERO_ATOL) -> ColumnScale:
    """Column scaling ``D_j = sqrt(sum_i J_ij**2)`` of paper Eq. 27.

    Parameters
    ----------
    jacobian : array_like, shape (rows, m)
        Stacked identification Jacobian (for a design, the pool's stacked blocks
        ``blocks.reshape(-1, m)``).
    zero_atol : float, optional
        A column whose norm is ``<= zero_atol * max_k ||J_k||`` is a zero column:
        it gets the scale 1 (it is never divided by ~0) and is listed in
        :attr:`ColumnScale.zero_columns`.  Dimensionless, in [0, 1); 0 makes
        only exactly-zero columns zero columns.

    Returns
    -------
    ColumnScale

    Raises
    ------
    ValueError
        If ``jacobian`` is not a finite 2-D array, or ``zero_atol`` is not in [0, 1).
    """
    jac = check_matrix(jacobian)
    if not 0.0 <= zero_atol < 1.0:
        raise ValueError(f"zero_atol must be in [0, 1); got {zero_atol}")
    norms = column_norms(jac)
    is_zero = norms <= zero_atol * norms.max()
    scale = np.where(is_zero, 1.0, norms)
    return ColumnScale(
        scale=scale,
        norms=norms,
        zero_columns=tuple(int(j) for j in np.flatnonzero(is_zero)),
    )


def scale_columns(jacobian: ArrayLike, zero_atol: float = DEFAULT_ZERO_ATOL) -> tuple[NDArray[np.float64], ColumnScale]:
    """The column-scaled Jacobian ``J diag(D)^-1`` of Eq. 27 and its scaling.

    Parameters
    ----------
    jacobian : array_like, shape (rows, m)
    zero_atol : float, optional
        As :func:`column_scale`: zero columns keep the scale 1 (stay zero).

    Returns
    -------
    scaled : numpy.ndarray, shape (rows, m)
        Unit-norm columns, except the zero columns.
    scale : ColumnScale

    Raises
    ------
    ValueError
        As :func:`column_scale`.
    """
    scale = column_scale(jacobian, zero_atol)
    return scale.apply(jacobian), scale


def pool_block_scale(blocks: NDArray[np.float64]) -> NDArray[np.float64]:
    """RMS over a pool of each column's block norm, ``sqrt(sum_i ||J_i[:, j]||^2 / N)``.

    Eq. 27's ``D_j`` of the stacked pool divided by ``sqrt(N)``: a scaled block
    has columns of unit RMS norm, and a design of ``n`` typical configurations
    has scaled columns of norm about ``sqrt(n)``.

    Parameters
    ----------
    blocks : numpy.ndarray, shape (N, r, m)
        Jacobian blocks of the ``N`` configurations of a pool (used as given).

    Returns
    -------
    numpy.ndarray, shape (m,)
        In the units of the Jacobian entries; 0 for a column that is zero over the pool.
    """
    return np.sqrt(np.einsum("nij,nij->j", blocks, blocks) / blocks.shape[0])


def singular_values(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """Singular values of ``matrix`` (rows, k), decreasing, shape ``(min(rows, k),)``."""
    return cast(NDArray[np.float64], np.linalg.svd(matrix, compute_uv=False))  # numpy's stubs widen float64 to floating


def numerical_rank(sigma: NDArray[np.float64], rtol: float = DEFAULT_RANK_RTOL, *, largest: float | None = None) -> int:
    """Numerical rank: how many singular values exceed ``rtol * largest``.

    Parameters
    ----------
    sigma : numpy.ndarray, shape (k,)
        Singular values, decreasing (as :func:`singular_values` returns them), of
        a column-scaled matrix.
    rtol : float, optional
        Relative threshold, dimensionless, in (0, 1).
    largest : float, optional
        Reference of the threshold; default ``sigma[0]``, the largest. Give the
        largest singular value of a whole matrix to count the rank of one of its
        column subsets against the same threshold.

    Returns
    -------
    int
        A matrix with ``k`` columns is singular when this is below ``k``.
    """
    reference = float(sigma[0]) if largest is None else float(largest)
    return int(np.count_nonzero(sigma > rtol * reference))


def scaled_inverse(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a symmetric positive definite ``matrix`` (k, k), computed on its unit-diagonal form.

    ``D⁻¹ (D⁻¹ H D⁻¹)⁻¹ D⁻¹`` with ``D = sqrt(diag(H))`` (the idea of Eq. 27's
    column scaling: an information matrix mixing metres, radians, kilograms and
    newtons is inverted at a condition number of its correlations, not of its
    units), symmetrised.
    """
    scale = np.sqrt(np.diag(matrix))
    outer = np.outer(scale, scale)
    inverse = np.linalg.inv(matrix / outer) / outer
    return 0.5 * (inverse + inverse.T)

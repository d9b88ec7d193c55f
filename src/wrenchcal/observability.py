r"""Observability indices of an identification Jacobian, and its column scaling.

The identification Jacobian :math:`J` stacks the :math:`r \times m` blocks
:math:`J_i = \partial w_i / \partial p` of the wrench :math:`w_i` of ``n``
configurations (paper Eqs. 23-24), so that it has ``n * r`` rows and ``m``
columns (one per parameter).  With its singular values
:math:`\sigma_1 \ge \dots \ge \sigma_m \ge 0` the five observability indices of
the literature (paper §4.1 and its reference [26]) are

.. math::

    O_1 = \frac{(\sigma_1 \sigma_2 \cdots \sigma_m)^{1/m}}{\sqrt{n}}
    \quad \text{(paper Eq. 25)}, \qquad
    O_2 = \frac{\sigma_m}{\sigma_1}, \qquad
    O_3 = \sigma_m, \qquad
    O_4 = \frac{\sigma_m^2}{\sigma_1}, \qquad
    O_5 = \Bigl(\sum_{i=1}^m \frac{1}{\sigma_i}\Bigr)^{-1}.

:math:`O_1` is evaluated as :math:`\exp(\tfrac{1}{m}\sum_i \log\sigma_i)/\sqrt{n}`
so that the product of ``m`` singular values can neither overflow nor
underflow.  Since :math:`\prod_i \sigma_i^2 = \det(J^T J)`, maximising
:math:`O_1` over designs of ``n`` configurations is maximising the determinant
of the information matrix :math:`M = J^T J` (D-optimality).  A rank-deficient
:math:`J` (some :math:`\sigma_i = 0`) has every index equal to 0.

The indices compare designs only when the columns are commensurable, which is
why they are evaluated on the column-scaled Jacobian of paper Eq. 27:
:math:`J_{\text{scal}} = J \, \mathrm{diag}(D_1, \dots, D_m)^{-1}` with
:math:`D_j = \sqrt{\sum_i J_{ij}^2}`, the Euclidean norm of column ``j``; the
scaled parameter errors map back by :math:`\Delta = \mathrm{diag}(D)^{-1}
\Delta_{\text{scal}}` (Eq. 27).  A column whose norm is negligible (the
parameter has no effect on the wrench) cannot be scaled to unit norm: it keeps
the scale 1 and is reported in :attr:`ColumnScale.zero_columns`.  The scaling
lives in :mod:`wrenchcal.scaling` (re-exported here: ``column_scale``,
``ColumnScale``, ``DEFAULT_ZERO_ATOL``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wrenchcal.scaling import DEFAULT_ZERO_ATOL, ColumnScale, column_scale
from wrenchcal.scaling import check_matrix as _check_matrix

__all__ = [
    "DEFAULT_ZERO_ATOL",
    "INDEX_NAMES",
    "ColumnScale",
    "ObservabilityIndices",
    "column_scale",
    "indices_of_jacobian",
    "observability_indices",
    "singular_values_of",
]

INDEX_NAMES: Final[tuple[str, ...]] = ("O1", "O2", "O3", "O4", "O5")
"""Names of the five observability indices, in the order of the paper's Table 4."""

@dataclass(frozen=True)
class ObservabilityIndices:
    """The five observability indices of one Jacobian.

    Attributes
    ----------
    O1 : float
        Geometric mean of the singular values divided by ``sqrt(n)``
        (paper Eq. 25); in the units of the (scaled) Jacobian entries.
    O2 : float
        Inverse condition number ``sigma_m / sigma_1``, dimensionless, in [0, 1].
    O3 : float
        Smallest singular value ``sigma_m``.
    O4 : float
        Noise amplification index ``sigma_m**2 / sigma_1``.
    O5 : float
        ``1 / sum(1 / sigma_i)``.
    """

    O1: float
    O2: float
    O3: float
    O4: float
    O5: float

    def as_dict(self) -> dict[str, float]:
        """Return the indices as ``{"O1": ..., ..., "O5": ...}`` (plain floats)."""
        return {name: float(getattr(self, name)) for name in INDEX_NAMES}


def _check_n_configs(n_configs: int) -> int:
    if isinstance(n_configs, bool) or not isinstance(n_configs, (int, np.integer)):
        raise ValueError(f"n_configs must be an integer; got {type(n_configs).__name__}")
    if n_configs < 1:
        raise ValueError(f"n_configs must be >= 1; got {n_configs}")
    return int(n_configs)


def singular_values_of(jacobian: ArrayLike) -> NDArray[np.float64]:
    """All ``m`` singular values of a Jacobian, in decreasing order.

    A tall matrix is first reduced to its ``m x m`` triangular QR factor ``R``
    (``J = Q R`` with orthonormal ``Q``, so ``J`` and ``R`` share their singular
    values); a wide one (``rows < m``) is padded with ``m - rows`` zeros.

    Parameters
    ----------
    jacobian : array_like, shape (rows, m)

    Returns
    -------
    numpy.ndarray, shape (m,)
    """
    jac = _check_matrix(jacobian)
    rows, m = jac.shape
    if rows > m:
        jac = cast(NDArray[np.float64], np.linalg.qr(jac, mode="r"))  # numpy's stubs type every mode as QRResult; "r" returns R alone
    sigma = np.linalg.svd(jac, compute_uv=False)
    return np.concatenate([sigma, np.zeros(m - sigma.shape[0])])


def observability_indices(singular_values: ArrayLike, n_configs: int) -> ObservabilityIndices:
    """Observability indices O1-O5 from the singular values of a Jacobian.

    Parameters
    ----------
    singular_values : array_like, shape (m,)
        The ``m`` singular values (any order; zeros allowed) of the column-scaled
        identification Jacobian, in the units of its entries.
    n_configs : int
        Number ``n`` of configurations stacked in the Jacobian (enters O1 only).

    Returns
    -------
    ObservabilityIndices
        All five indices; each is 0 when some singular value is 0.

    Raises
    ------
    ValueError
        If ``singular_values`` is not a non-empty 1-D array of finite,
        non-negative numbers, or ``n_configs`` is not a positive integer.
    """
    sigma = np.asarray(singular_values, dtype=float)
    if sigma.ndim != 1 or sigma.shape[0] == 0:
        raise ValueError(f"singular_values must have shape (m,) with m >= 1; got shape {sigma.shape}")
    if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError("singular_values must be finite and non-negative")
    n = _check_n_configs(n_configs)
    sigma = np.sort(sigma)[::-1]
    largest, smallest = float(sigma[0]), float(sigma[-1])
    if smallest == 0.0:
        return ObservabilityIndices(O1=0.0, O2=0.0, O3=0.0, O4=0.0, O5=0.0)
    o1 = float(np.exp(np.mean(np.log(sigma))) / np.sqrt(n))
    return ObservabilityIndices(
        O1=o1,
        O2=smallest / largest,
        O3=smallest,
        O4=smallest * (smallest / largest),
        O5=float(1.0 / np.sum(1.0 / sigma)),
    )


def indices_of_jacobian(jacobian: ArrayLike, n_configs: int) -> ObservabilityIndices:
    """Observability indices O1-O5 of a (column-scaled) identification Jacobian.

    Parameters
    ----------
    jacobian : array_like, shape (rows, m)
        Stacked Jacobian of paper Eq. 23, normally ``rows = 6 * n_configs``.
        It is used as given: scale it first (:func:`column_scale`).
    n_configs : int
        Number ``n`` of configurations stacked in ``jacobian``.

    Returns
    -------
    ObservabilityIndices

    Raises
    ------
    ValueError
        If ``jacobian`` is not a finite 2-D array with at least one column.
    """
    return observability_indices(singular_values_of(jacobian), n_configs)

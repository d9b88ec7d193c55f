r"""Parameter identification by scaled Gauss–Newton (paper §4.2, Eqs. 26–28).

The caller supplies a prediction function ``predict(p) -> Prediction`` that maps
the full SI parameter vector ``p`` (P,) to the predicted measurements ``y(p)``
(M,), ordered like the measured vector ``y_meas`` (for the wrench model: the
stacked ``[Fx, Fy, Fz, Tx, Ty, Tz]`` of every configuration, Eq. 26), with their
Jacobian ``J = ∂y/∂p`` (M, P). Only the ``k`` *free* (identifiable) parameters are
estimated; the others keep their start values. This module knows nothing of
robots.

Weighted residual and cost
--------------------------
With weights ``w_i = 1/σ_i`` (``W = diag(w²)``; all ones when ``weights`` is
None, the paper's unweighted mix of N and N·m),

.. math::

    r = y_{meas} - y(p), \qquad
    C(p) = \sum_i (w_i r_i)^2 = r^T W r .

``C`` is the plain weighted sum of squares (no factor ½, unlike
``scipy.optimize.OptimizeResult.cost``).

One Gauss–Newton iteration (method ``"gauss-newton"``, the paper's)
--------------------------------------------------------------------
``J_w = diag(w) J[:, free]``.

* Column scaling, Eq. 27: ``D_j = sqrt(Σ_i J_w,ij²)``, ``J_scal = J_w D⁻¹``.
* Scaled step, Eq. 26: ``Δ_scal = argmin ‖J_scal Δ_scal − diag(w) r‖``, solved
  by ``numpy.linalg.lstsq`` (SVD), never by forming ``J_scalᵀ J_scal``.
* Unscaling, Eq. 27: ``Δ = D⁻¹ Δ_scal``.
* Update, Eq. 28, iterated: ``p ← p + Δ``, with ``J`` recomputed at the new ``p``
  (the paper restarts from step (a) with the latest identified vector).

Stopping rule
-------------
The paper stops when the RMSE between two successive parameter vectors is
below a tolerance. Parameters mix metres, radians and kilograms, so the RMSE is
taken on the *scaled* step::

    step_rmse = sqrt(mean_j (D_j Δ_j)²) = RMS(Δ_scal),

where ``D_j |Δ_j|`` is the size of the change in the (weighted) predictions
caused by parameter ``j``'s update: it is in units of the measurements when
``weights`` is None (N and N·m mixed, as the paper's residual) and in units of
σ when weights are ``1/σ``. The run stops with

* ``CONVERGED_STEP`` when an accepted full Gauss–Newton step has
  ``step_rmse <= step_tolerance``;
* ``CONVERGED_RESIDUAL`` when an accepted full step changes the cost by at most
  ``residual_tolerance · C``, or when the linear model of the step predicts a
  decrease ``‖J_scal Δ_scal‖² <= residual_tolerance · C`` (the round-off floor of
  a noisy problem);
* ``MAX_ITERATIONS`` after ``max_iterations`` iterations;
* ``INVALID_MODEL`` when ``predict(p_start).valid`` is False;
* ``SINGULAR`` when a free column of ``J_w`` is zero or the reciprocal condition
  number of ``J_scal`` is ``<= singular_rtol`` (the free set is not
  identifiable there), at any iterate or at the solution;
* ``NO_PROGRESS`` when no trial step of the step control is valid and lowers
  the cost (usually a Jacobian inconsistent with the values).

Step control
------------
A trial ``p + t Δ`` is accepted when the model is valid there and the cost does
not increase. The full step (``t = 1``) is tried first, then ``t`` is multiplied
by ``backtrack_factor`` (½: step halving) up to ``max_halvings`` times; when
all fail, Levenberg–Marquardt steps ``argmin ‖J_scal δ − diag(w) r‖² + λ‖δ‖²``
are tried with ``λ = initial_damping · damping_growth^i`` (dimensionless, as the
scaled columns have unit norm). Rejected trials and shortened steps are counted
in the result.

Robust losses (method ``"gauss-newton"``, ``IdentifySettings.loss``)
--------------------------------------------------------------------
With a loss other than ``'linear'`` the iteration minimises scipy's robust
objective ``C_ρ(p) = f² Σ_i ρ(z_i)``, ``z_i = (w_i r_i / f)²`` (``f``:
``f_scale``; ``ρ`` as ``scipy.optimize.least_squares`` defines it: soft_l1
``2(√(1+z) − 1)``, huber ``z`` up to 1 then ``2√z − 1``, cauchy ``ln(1+z)``,
arctan ``arctan z``): every iteration solves the scaled problem above on rows
rescaled at the current residuals as ``least_squares`` rescales them (Triggs et
al., "Bundle adjustment — a modern synthesis", 2000, §4.3): the Jacobian row by
``s_i = √max(ρ'_i + 2 z_i ρ''_i, c ρ'_i)`` (``c`` = :data:`CURVATURE_FLOOR`,
0.1, where scipy uses machine epsilon and a trust region), the residual by
``ρ'_i / s_i``. The linearised problem then has the gradient of ``C_ρ``
(``−2 J_wᵀ diag(ρ') w r``) and a Gauss–Newton matrix that includes the loss's
curvature, so its step is a descent
direction of ``C_ρ`` that converges about as fast as least squares does (plain
reweighting by ``√ρ'`` converges only linearly: hundreds of iterations on a
recording with gross errors). The step control accepts a trial that does not raise
``C_ρ``, and the tolerances apply to ``C_ρ`` and to the rescaled step, so the fixed
point is the stationary point of ``C_ρ`` that ``least_squares`` finds, without
importing scipy.optimize (about 0.5 s of a command's start). ``cost`` stays the
plain ``C`` at the solution; ``cost_history`` holds ``C_ρ``.

Method ``"scipy"``
------------------
``scipy.optimize.least_squares`` on the free parameters with the caller's
Jacobian, ``x_scale='jac'`` (its equivalent of the Eq. 27 column scaling) and a
configurable ``method`` ('trf' or 'lm'), ``loss`` and ``f_scale``. Where the
model is invalid the residual vector is filled with the large finite value
``invalid_residual_factor · (1 + max_i |w_i r_i(p_start)|)`` (and the Jacobian
with zeros), so the solver sees a cost far above the start and retreats (with
the bounded 'arctan' loss that penalty saturates and is weak).

Covariance at the solution
--------------------------
With the SVD ``J_scal = U S Vᵀ``,
``(J_wᵀ J_w)⁻¹ = (Jᵀ W J)⁻¹ = D⁻¹ V S⁻² Vᵀ D⁻¹`` and

* ``covariance="estimated"``: ``Cov = σ̂² (Jᵀ W J)⁻¹`` with
  ``σ̂² = C / (M − k)`` (the residuals estimate a common variance factor;
  with weights None this assumes all measurements share one σ);
* ``covariance="known"``: ``Cov = (Jᵀ W J)⁻¹``; requires weights that are the
  true ``1/σ``.

The Gauss–Newton covariance is reported for every loss, including robust ones.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import numbers
from dataclasses import dataclass, field
from typing import Callable, Iterator, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wrenchcal.errors import format_items
from wrenchcal.scaling import column_norms, numerical_rank, singular_values

__all__ = [
    "IdentificationResult",
    "IdentifySettings",
    "IdentifyStatus",
    "Prediction",
    "ScipySettings",
    "StepControlSettings",
    "TerminationSettings",
    "identify",
]


class IdentifyStatus(enum.IntEnum):
    """How an identification stopped (``success`` is ``status > 0``)."""

    NO_PROGRESS = -3
    """No trial step was valid and lowered the cost."""
    SINGULAR = -2
    """The scaled Jacobian of the free parameters is rank deficient."""
    INVALID_MODEL = -1
    """The model cannot be evaluated at the start (or at scipy's solution)."""
    MAX_ITERATIONS = 0
    """The iteration (or scipy evaluation) cap was reached."""
    CONVERGED_STEP = 1
    """RMSE of the scaled step below ``step_tolerance`` (scipy: ``xtol``)."""
    CONVERGED_RESIDUAL = 2
    """Relative change of the cost below ``residual_tolerance`` (scipy: ``ftol``)."""
    CONVERGED_GRADIENT = 3
    """scipy only: the scaled gradient is below ``gtol``."""


@dataclass(frozen=True)
class Prediction:
    """What the model predicts at one parameter vector.

    Attributes
    ----------
    values : ndarray, shape (M,)
        Predicted measurements, ordered as the measured vector (SI units,
        e.g. N and N·m of the stacked wrenches).
    jacobian : ndarray, shape (M, P)
        ``∂values/∂p``; only the columns of free parameters are used.
    valid : bool
        False when the model cannot be evaluated at ``p`` (e.g. a mechanism
        cannot close); ``values`` and ``jacobian`` are then ignored.
    """

    values: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    valid: bool = True


@dataclass(frozen=True)
class TerminationSettings:
    """When the Gauss–Newton iteration stops.

    Attributes
    ----------
    max_iterations : int
        Cap on the Gauss–Newton iterations (linear solves of Eq. 26).
    step_tolerance : float
        Threshold on ``RMS(Δ_scal)``, the RMSE of the scaled step between two
        successive parameter vectors (units of the weighted measurements).
    residual_tolerance : float
        Threshold on the relative change of the cost, ``|ΔC| / C``.
    parameter_tolerance : float
        Threshold on the largest relative change of a free parameter in an
        accepted step, ``max_j |Δp_j| / max(|p_j|, parameter_floor)``: stops at
        the round-off floor, where the weighted tolerances above cannot be met
        (very precise data, large weights).
    parameter_floor : float
        Magnitude below which a parameter's change is taken relative to this
        value instead, SI (1e-3: 1 mm, 1 mrad, 1 g).
    """

    max_iterations: int = 100
    step_tolerance: float = 1e-10
    residual_tolerance: float = 1e-12
    parameter_tolerance: float = 1e-13
    parameter_floor: float = 1e-3

    def __post_init__(self) -> None:
        _require_positive_int("max_iterations", self.max_iterations)
        _require_positive("step_tolerance", self.step_tolerance)
        _require_positive("residual_tolerance", self.residual_tolerance)
        _require_positive("parameter_tolerance", self.parameter_tolerance)
        _require_positive("parameter_floor", self.parameter_floor)


@dataclass(frozen=True)
class StepControlSettings:
    """How a step that is invalid or raises the cost is shortened.

    Attributes
    ----------
    max_halvings : int
        Number of times the Gauss–Newton step is shortened by
        ``backtrack_factor`` after the full step is rejected.
    backtrack_factor : float
        Factor in (0, 1) applied to the step length at each shortening.
    max_damping_trials : int
        Number of Levenberg–Marquardt trials after the shortened steps fail
        (0 disables the fallback).
    initial_damping : float
        First damping ``λ`` (dimensionless: relative to the unit-norm scaled
        columns).
    damping_growth : float
        Factor (> 1) by which ``λ`` grows between damping trials.
    """

    max_halvings: int = 12
    backtrack_factor: float = 0.5
    max_damping_trials: int = 10
    initial_damping: float = 1e-3
    damping_growth: float = 10.0

    def __post_init__(self) -> None:
        _require_nonnegative_int("max_halvings", self.max_halvings)
        if not 0.0 < self.backtrack_factor < 1.0:
            raise ValueError(
                f"backtrack_factor must lie in (0, 1), got {self.backtrack_factor!r}"
            )
        _require_nonnegative_int("max_damping_trials", self.max_damping_trials)
        _require_positive("initial_damping", self.initial_damping)
        if not self.damping_growth > 1.0:
            raise ValueError(f"damping_growth must be > 1, got {self.damping_growth!r}")


_Derivatives = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def _soft_l1(z: NDArray[np.float64]) -> _Derivatives:
    t = 1.0 + z
    root = np.sqrt(t)
    return 2.0 * (root - 1.0), 1.0 / root, -0.5 / (t * root)


def _huber(z: NDArray[np.float64]) -> _Derivatives:
    inside = z <= 1.0
    outside = np.where(inside, 1.0, z)  # no division by a zero z inside
    root = np.sqrt(outside)
    return np.where(inside, z, 2.0 * root - 1.0), np.where(inside, 1.0, 1.0 / root), np.where(inside, 0.0, -0.5 / (outside * root))


def _cauchy(z: NDArray[np.float64]) -> _Derivatives:
    t = 1.0 + z
    return np.log1p(z), 1.0 / t, -1.0 / (t * t)


def _arctan(z: NDArray[np.float64]) -> _Derivatives:
    t = 1.0 + z * z
    return np.arctan(z), 1.0 / t, -2.0 * z / (t * t)


LOSSES: dict[str, Callable[[NDArray[np.float64]], _Derivatives] | None] = {
    "linear": None,
    "soft_l1": _soft_l1,
    "huber": _huber,
    "cauchy": _cauchy,
    "arctan": _arctan,
}
"""The losses ``ρ(z)`` of ``scipy.optimize.least_squares``: ``z -> (ρ(z), ρ'(z), ρ''(z))`` (None: least squares)."""

CURVATURE_FLOOR = 0.1
"""A row's Gauss–Newton weight ``s² = ρ' + 2 z ρ''`` is at least this fraction of ``ρ'``.

Past the bend of huber, cauchy and arctan the loss's curvature is zero or
negative; scipy floors it at machine epsilon and relies on its trust region, but
a line search on that problem solves for residuals ``ρ'/s`` of 10⁸ and loses the
step to rounding. With the floor such rows weigh as in iteratively reweighted
least squares (times the floor), and soft-L1 rows with ``z < 9`` (within 3
``f_scale``) keep their exact curvature."""


@dataclass(frozen=True)
class ScipySettings:
    """Options of method ``"scipy"`` (passed to ``scipy.optimize.least_squares``).

    Attributes
    ----------
    method : {'trf', 'lm'}
        scipy's algorithm.
    loss : str
        'linear', 'soft_l1', 'huber', 'cauchy' or 'arctan'; 'lm' needs 'linear'.
    f_scale : float
        Soft margin between inlier and outlier residuals (weighted units).
    ftol, xtol, gtol : float
        scipy's tolerances on the cost change, step and gradient (>= machine
        epsilon).
    max_nfev : int or None
        Cap on residual evaluations; None is scipy's default.
    invalid_residual_factor : float
        Where the model is invalid every residual is
        ``invalid_residual_factor · (1 + max|w r(p_start)|)``.
    """

    method: Literal["trf", "lm"] = "trf"
    loss: Literal["linear", "soft_l1", "huber", "cauchy", "arctan"] = "linear"
    f_scale: float = 1.0
    ftol: float = 1e-12
    xtol: float = 1e-12
    gtol: float = 1e-12
    max_nfev: int | None = None
    invalid_residual_factor: float = 1e3

    def __post_init__(self) -> None:
        if self.method not in ("trf", "lm"):
            raise ValueError(f"method must be 'trf' or 'lm', got {self.method!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {tuple(LOSSES)}, got {self.loss!r}")
        if self.method == "lm" and self.loss != "linear":
            raise ValueError(f"method 'lm' needs loss 'linear', got {self.loss!r}")
        _require_positive("f_scale", self.f_scale)
        eps = float(np.finfo(float).eps)
        for name in ("ftol", "xtol", "gtol"):
            value = getattr(self, name)
            if not value >= eps:
                raise ValueError(f"{name} must be >= machine epsilon {eps:.3g}, got {value!r}")
        if self.max_nfev is not None:
            _require_positive_int("max_nfev", self.max_nfev)
        _require_positive("invalid_residual_factor", self.invalid_residual_factor)


@dataclass(frozen=True)
class IdentifySettings:
    """Settings of :func:`identify`.

    Attributes
    ----------
    method : {'gauss-newton', 'scipy'}
        The paper's scaled Gauss–Newton, or ``scipy.optimize.least_squares``.
    covariance : {'estimated', 'known'}
        'estimated': ``σ̂² (JᵀWJ)⁻¹`` with ``σ̂² = C/(M − k)``; 'known':
        ``(JᵀWJ)⁻¹``, weights being the true ``1/σ`` (requires weights).
    singular_rtol : float
        The scaled Jacobian counts as singular when ``s_min/s_max`` is at or
        below this value.
    termination : TerminationSettings
        Stopping rule of the Gauss–Newton method.
    step_control : StepControlSettings
        Backtracking and damping of the Gauss–Newton method.
    scipy : ScipySettings
        Options of the scipy method (its loss is ``scipy.loss``).
    loss : {'linear', 'soft_l1', 'huber', 'cauchy', 'arctan'}
        Gauss–Newton method: the loss on the weighted residuals ('linear':
        least squares; the others on rows rescaled for the loss, see the
        module notes).
    f_scale : float
        Gauss–Newton method: soft margin between inlier and outlier weighted
        residuals of a robust loss (units of ``w r``).
    """

    method: Literal["gauss-newton", "scipy"] = "gauss-newton"
    covariance: Literal["estimated", "known"] = "estimated"
    singular_rtol: float = 1e-10
    termination: TerminationSettings = field(default_factory=TerminationSettings)
    step_control: StepControlSettings = field(default_factory=StepControlSettings)
    scipy: ScipySettings = field(default_factory=ScipySettings)
    loss: Literal["linear", "soft_l1", "huber", "cauchy", "arctan"] = "linear"
    f_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.method not in ("gauss-newton", "scipy"):
            raise ValueError(
                f"method must be 'gauss-newton' or 'scipy', got {self.method!r}"
            )
        if self.covariance not in ("estimated", "known"):
            raise ValueError(
                f"covariance must be 'estimated' or 'known', got {self.covariance!r}"
            )
        if not 0.0 < self.singular_rtol < 1.0:
            raise ValueError(f"singular_rtol must lie in (0, 1), got {self.singular_rtol!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {tuple(LOSSES)}, got {self.loss!r}")
        _require_positive("f_scale", self.f_scale)
        for name, kind in (
            ("termination", TerminationSettings),
            ("step_control", StepControlSettings),
            ("scipy", ScipySettings),
        ):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {kind.__name__}")


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    p : ndarray, shape (P,)
        Identified parameters (SI); fixed entries equal ``p_start``. On
        ``INVALID_MODEL`` and ``SINGULAR`` it is the last valid iterate.
    free : ndarray of int, shape (k,)
        Indices of the free parameters, ascending.
    success : bool
        ``status > 0``.
    status : IdentifyStatus
        How the run stopped.
    message : str
        Human-readable reason.
    method : str
        'gauss-newton' or 'scipy'.
    iterations : int
        Accepted updates (Eq. 28). scipy: Jacobian evaluations after the start.
    n_evaluations : int
        Calls of ``predict``. scipy: residual evaluations (``nfev``).
    cost : float
        Final weighted cost ``C = Σ (w r)²`` (NaN on an invalid start).
    cost_history : ndarray, shape (iterations + 1,)
        Cost at the start and after every accepted update (``C``; ``C_ρ`` with
        a robust ``loss``); empty on an invalid start. scipy: start and final
        ``C`` only.
    step_rmse_history : ndarray, shape (iterations,)
        RMSE of the scaled step taken at every accepted update. scipy: empty
        (scipy does not expose its iterates).
    rejected_trials : int
        Trial points rejected because the model was invalid or the cost rose.
        scipy: evaluations where the model was invalid.
    shortened_steps : int
        Accepted updates that were not the full Gauss–Newton step.
    damped_steps : int
        Of those, the ones from the Levenberg–Marquardt fallback.
    residuals : ndarray, shape (M,)
        ``measured − values`` at ``p``, unweighted (NaN on an invalid start).
    residual_rms : float
        ``sqrt(mean(r²))``, unweighted (units of the measurements).
    weighted_residual_rms : float
        ``sqrt(mean((w r)²)) = sqrt(C/M)``; equals ``residual_rms`` without
        weights.
    sigma2 : float
        Variance factor in the covariance: ``C/(M − k)`` ('estimated') or 1.0
        ('known').
    covariance : ndarray, shape (k, k)
        Covariance of the free parameters (SI units squared); NaN when the
        Jacobian at ``p`` is singular or unavailable.
    standard_errors : ndarray, shape (P,)
        ``sqrt(diag(covariance))`` at the free entries, 0.0 at fixed ones (a
        fixed parameter is taken as exact).
    condition_number : float
        ``s_max/s_min`` of the scaled weighted Jacobian ``J_scal`` at ``p``
        (inf when singular, NaN when unavailable).
    """

    p: NDArray[np.float64]
    free: NDArray[np.intp]
    success: bool
    status: IdentifyStatus
    message: str
    method: str
    iterations: int
    n_evaluations: int
    cost: float
    cost_history: NDArray[np.float64]
    step_rmse_history: NDArray[np.float64]
    rejected_trials: int
    shortened_steps: int
    damped_steps: int
    residuals: NDArray[np.float64]
    residual_rms: float
    weighted_residual_rms: float
    sigma2: float
    covariance: NDArray[np.float64]
    standard_errors: NDArray[np.float64]
    condition_number: float


PredictFn = Callable[[NDArray[np.float64]], Prediction]


def identify(
    predict: PredictFn,
    measured: ArrayLike,
    p_start: ArrayLike,
    free: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    settings: IdentifySettings | None = None,
) -> IdentificationResult:
    """Identify the free parameters that best explain the measurements.

    Parameters
    ----------
    predict : callable
        ``predict(p) -> Prediction`` for a full parameter vector ``p`` (P,) in
        SI units; it receives a copy and may keep it.
    measured : array_like, shape (M,)
        Measured values, ordered as ``Prediction.values``.
    p_start : array_like, shape (P,)
        Start of the iteration (the nominal parameters in the paper).
    free : array_like
        The identifiable parameters: int indices (k,) into ``p`` (unique, in
        ``[0, P)``) or a boolean mask (P,).
    weights : array_like, shape (M,), optional
        ``1/σ_i`` per measurement (> 0). None: unweighted, as the paper.
    settings : IdentifySettings, optional
        Method, covariance and solver settings; defaults when None.

    Returns
    -------
    IdentificationResult
        See its attributes; check ``success`` and ``message``.

    Raises
    ------
    ValueError
        On a wrong shape, a non-finite value, bad ``free`` indices, too few
        measurements (``M >= k``, ``M > k`` with ``covariance='estimated'``),
        ``covariance='known'`` without weights, or a ``Prediction`` of the wrong
        shape or with non-finite entries while ``valid``.
    TypeError
        When ``predict`` does not return a :class:`Prediction`.
    """
    settings = IdentifySettings() if settings is None else settings
    if not isinstance(settings, IdentifySettings):
        raise TypeError(f"settings must be an IdentifySettings, got {type(settings).__name__}")
    problem = _Problem.build(predict, measured, p_start, free, weights, settings)
    if settings.method == "gauss-newton":
        return _solve_gauss_newton(problem)
    return _solve_scipy(problem)


# --------------------------------------------------------------------------- #
# Validation
# --------------------------------------------------------------------------- #


def _require_positive(name: str, value: float) -> None:
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (real and np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _require_positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")


def _require_nonnegative_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be an int >= 0, got {value!r}")


def _check_vector(
    name: str, value: ArrayLike, expected: str, size: int | None = None
) -> NDArray[np.float64]:
    """Convert to a finite 1-D float array, raising ``ValueError`` naming ``name``.

    ``expected`` is the shape shown in the message, e.g. ``"(M,)"``.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers: {error}") from None
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"{name} has non-finite values at indices [{format_items(bad.tolist())}]")
    return array


def _check_free(free: ArrayLike, n_params: int) -> NDArray[np.intp]:
    array = np.asarray(free)
    if array.size == 0:
        raise ValueError("free selects no parameter; give at least one index")
    if array.dtype == bool:
        if array.shape != (n_params,):
            raise ValueError(
                f"free as a boolean mask must have shape ({n_params},), got {array.shape}"
            )
        return np.flatnonzero(array)
    if not np.issubdtype(array.dtype, np.integer):
        raise ValueError(
            f"free must hold int indices or be a boolean mask, got dtype {array.dtype}"
        )
    if array.ndim != 1:
        raise ValueError(f"free as indices must have shape (k,), got {array.shape}")
    out_of_range = array[(array < 0) | (array >= n_params)]
    if out_of_range.size:
        raise ValueError(
            f"free indices must lie in [0, {n_params}), got [{format_items(out_of_range.tolist())}]"
        )
    values, counts = np.unique(array, return_counts=True)
    if np.any(counts > 1):
        raise ValueError(f"free indices must be unique, repeated: [{format_items(values[counts > 1].tolist())}]")
    return values.astype(np.intp)


# --------------------------------------------------------------------------- #
# The validated problem, shared by both solvers
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class _Evaluation:
    """A checked prediction with the weighted residual and free Jacobian."""

    valid: bool
    residuals: NDArray[np.float64]  # (M,) measured - values, unweighted
    weighted_residuals: NDArray[np.float64]  # (M,)
    weighted_jacobian: NDArray[np.float64]  # (M, k) diag(w) J[:, free]
    cost: float


@dataclass
class _Counters:
    evaluations: int = 0
    rejected: int = 0
    shortened: int = 0
    damped: int = 0


@dataclass(frozen=True)
class _Problem:
    predict: PredictFn
    measured: NDArray[np.float64]
    p_start: NDArray[np.float64]
    free: NDArray[np.intp]
    weights: NDArray[np.float64]
    settings: IdentifySettings
    counters: _Counters

    @classmethod
    def build(
        cls,
        predict: PredictFn,
        measured: ArrayLike,
        p_start: ArrayLike,
        free: ArrayLike,
        weights: ArrayLike | None,
        settings: IdentifySettings,
    ) -> _Problem:
        if not callable(predict):
            raise TypeError("predict must be callable: predict(p) -> Prediction")
        y = _check_vector("measured", measured, "(M,)")
        p0 = _check_vector("p_start", p_start, "(P,)")
        free_idx = _check_free(free, p0.shape[0])
        if weights is None:
            if settings.covariance == "known":
                raise ValueError(
                    "covariance='known' needs weights = 1/sigma per measurement; "
                    "got weights=None"
                )
            w = np.ones_like(y)
        else:
            w = _check_vector("weights", weights, f"(M,) = ({y.shape[0]},)", size=y.shape[0])
            if np.any(w <= 0):
                raise ValueError(
                    f"weights must be > 0 (1/sigma), got non-positive values at "
                    f"indices [{format_items(np.flatnonzero(w <= 0).tolist())}]"
                )
        k = free_idx.shape[0]
        needed = k + 1 if settings.covariance == "estimated" else k
        if y.shape[0] < needed:
            reason = " (covariance='estimated' needs M > k)" if needed > k else ""
            raise ValueError(
                f"measured has {y.shape[0]} values; {k} free parameters need at least "
                f"{needed} measurements{reason}"
            )
        return cls(predict, y, p0, free_idx, w, settings, _Counters())

    @property
    def n_measurements(self) -> int:
        return self.measured.shape[0]

    def with_free(self, p: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Copy of ``p`` with the free entries replaced by ``x``."""
        out = p.copy()
        out[self.free] = x
        return out

    def evaluate(self, p: NDArray[np.float64]) -> _Evaluation:
        """Call ``predict`` once and check its output."""
        self.counters.evaluations += 1
        prediction = self.predict(p.copy())
        if not isinstance(prediction, Prediction):
            raise TypeError(f"predict must return a Prediction, got {type(prediction).__name__}")
        if not isinstance(prediction.valid, (bool, np.bool_)):
            raise TypeError(
                f"Prediction.valid must be a bool, got {type(prediction.valid).__name__}"
            )
        m, n_params = self.n_measurements, self.p_start.shape[0]
        if not prediction.valid:
            nan_m = np.full(m, np.nan)
            return _Evaluation(False, nan_m, nan_m, np.full((m, self.free.size), np.nan), np.nan)
        values = np.asarray(prediction.values, dtype=float)
        jacobian = np.asarray(prediction.jacobian, dtype=float)
        if values.shape != (m,):
            raise ValueError(f"Prediction.values must have shape ({m},), got {values.shape}")
        if jacobian.shape != (m, n_params):
            raise ValueError(
                f"Prediction.jacobian must have shape ({m}, {n_params}), got {jacobian.shape}"
            )
        jac_free = jacobian[:, self.free]
        if not (np.all(np.isfinite(values)) and np.all(np.isfinite(jac_free))):
            raise ValueError(
                "predict returned non-finite values or free Jacobian columns with "
                "valid=True; return valid=False where the model cannot be evaluated"
            )
        residuals = self.measured - values
        weighted = self.weights * residuals
        return _Evaluation(
            True,
            residuals,
            weighted,
            self.weights[:, None] * jac_free,
            float(weighted @ weighted),
        )


@dataclass(frozen=True)
class _Linearisation:
    """Column-scaled weighted Jacobian (Eq. 27) and its singularity check."""

    scales: NDArray[np.float64]  # (k,) D_j
    scaled: NDArray[np.float64]  # (M, k) J_scal
    singular_message: str  # empty when the Jacobian is regular

    @classmethod
    def of(cls, evaluation: _Evaluation, free: NDArray[np.intp], rtol: float) -> _Linearisation:
        jac = evaluation.weighted_jacobian
        scales = column_norms(jac)
        zero = scales == 0.0
        if np.any(zero):
            return cls(
                scales,
                jac,
                f"zero Jacobian columns for parameters [{format_items(free[zero].tolist())}] "
                "(they do not affect the measurements)",
            )
        scaled = jac / scales
        sv = singular_values(scaled)
        rcond = sv[-1] / sv[0]
        message = "" if numerical_rank(sv, rtol) == sv.shape[0] else (
            f"reciprocal condition number {rcond:.3g} of the scaled Jacobian "
            f"<= singular_rtol {rtol:g}"
        )
        return cls(scales, scaled, message)


def _rms(x: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(x**2)))


# --------------------------------------------------------------------------- #
# Gauss–Newton (Eqs. 26–28) with step control
# --------------------------------------------------------------------------- #


def _trial_steps(
    lin: _Linearisation,
    rhs: NDArray[np.float64],
    step: NDArray[np.float64],
    control: StepControlSettings,
) -> Iterator[tuple[str, NDArray[np.float64]]]:
    """Scaled trial steps: full, shortened, then Levenberg–Marquardt damped."""
    yield "full", step
    length = 1.0
    for _ in range(control.max_halvings):
        length *= control.backtrack_factor
        yield "shortened", length * step
    k = step.shape[0]
    augmented_rhs = np.concatenate([rhs, np.zeros(k)])
    damping = control.initial_damping
    for _ in range(control.max_damping_trials):
        augmented = np.vstack([lin.scaled, np.sqrt(damping) * np.eye(k)])
        yield "damped", np.linalg.lstsq(augmented, augmented_rhs, rcond=None)[0]
        damping *= control.damping_growth


@dataclass(frozen=True)
class _Objective:
    """What the Gauss–Newton iteration minimises: ``C``, or ``C_ρ`` of a robust loss, and the rows its linearisation solves."""

    loss: Callable[[NDArray[np.float64]], _Derivatives] | None
    f_scale: float

    def _z(self, evaluation: _Evaluation) -> NDArray[np.float64]:
        return (evaluation.weighted_residuals / self.f_scale) ** 2

    def value(self, evaluation: _Evaluation) -> float:
        """``C`` (the linear loss) or ``C_ρ = f² Σ ρ(z)``."""
        if self.loss is None:
            return evaluation.cost
        return float(self.f_scale**2 * np.sum(self.loss(self._z(evaluation))[0]))

    def reweighted(self, evaluation: _Evaluation) -> _Evaluation:
        """``evaluation`` with each weighted row rescaled for the robust loss (itself for the linear loss).

        The Jacobian row is multiplied by ``s = √max(ρ' + 2 z ρ'', c ρ')``
        (:data:`CURVATURE_FLOOR` ``c``) and the residual by ``ρ'/s`` (Triggs et
        al., as ``least_squares`` does, with another floor): the linearised
        problem's gradient is that of ``C_ρ`` and its Gauss–Newton matrix
        ``Σ s² J Jᵀ`` includes the loss's curvature, so the iteration converges
        about as fast as on a least-squares problem.
        """
        if self.loss is None:
            return evaluation
        z = self._z(evaluation)
        _, slope, curvature = self.loss(z)
        rows = np.sqrt(np.maximum(slope + 2.0 * z * curvature, CURVATURE_FLOOR * slope))
        return dataclasses.replace(
            evaluation,
            weighted_residuals=(slope / rows) * evaluation.weighted_residuals,
            weighted_jacobian=rows[:, None] * evaluation.weighted_jacobian,
        )


def _solve_gauss_newton(problem: _Problem) -> IdentificationResult:
    settings = problem.settings
    term = settings.termination
    counters = problem.counters
    objective = _Objective(LOSSES[settings.loss], settings.f_scale)
    p = problem.p_start.copy()
    current = problem.evaluate(p)
    if not current.valid:
        return _finish(
            problem, p, current, [], [], IdentifyStatus.INVALID_MODEL,
            "the model is invalid at p_start (predict returned valid=False); "
            "no iteration was made",
            iterations=0,
            n_evaluations=counters.evaluations,
        )
    current_value = objective.value(current)
    costs = [current_value]
    steps: list[float] = []
    status = IdentifyStatus.MAX_ITERATIONS
    message = ""
    for iteration in range(1, term.max_iterations + 1):
        model = objective.reweighted(current)
        lin = _Linearisation.of(model, problem.free, settings.singular_rtol)
        if lin.singular_message:
            status = IdentifyStatus.SINGULAR
            message = f"iteration {iteration}: {lin.singular_message}"
            break
        rhs = model.weighted_residuals
        gn_step = cast(NDArray[np.float64], np.linalg.lstsq(lin.scaled, rhs, rcond=None)[0])  # Eq. 26; numpy's stubs widen float64 to floating
        gn_rmse = _rms(gn_step)
        predicted_decrease = float(np.sum((lin.scaled @ gn_step) ** 2))
        step_small = gn_rmse <= term.step_tolerance
        decrease_small = predicted_decrease <= term.residual_tolerance * current_value
        trials = _trial_steps(lin, rhs, gn_step, settings.step_control)
        if step_small or decrease_small:
            trials = itertools.islice(trials, 1)  # at the tolerance: the full step only
        accepted = None
        for kind, scaled_step in trials:
            candidate_p = p.copy()
            candidate_p[problem.free] += scaled_step / lin.scales  # Eqs. 27-28
            candidate = problem.evaluate(candidate_p)
            if candidate.valid and (candidate_value := objective.value(candidate)) <= current_value:
                accepted = (kind, scaled_step, candidate_p, candidate, candidate_value)
                break
            counters.rejected += 1
        if accepted is None:
            if step_small:
                status = IdentifyStatus.CONVERGED_STEP
                message = (
                    f"converged: scaled step RMSE {gn_rmse:.3g} <= step_tolerance "
                    f"{term.step_tolerance:g} (last step not applied: it did not lower the cost)"
                )
            elif decrease_small:
                status = IdentifyStatus.CONVERGED_RESIDUAL
                message = (
                    f"converged: predicted relative cost decrease "
                    f"{predicted_decrease / current_value:.3g} <= residual_tolerance "
                    f"{term.residual_tolerance:g} (last step not applied)"
                )
            else:
                status = IdentifyStatus.NO_PROGRESS
                message = (
                    f"iteration {iteration}: no trial step was valid and lowered the "
                    "cost; check that the Jacobian matches the values"
                )
            break
        kind, scaled_step, p, current, candidate_value = accepted
        previous_cost, current_value = current_value, candidate_value
        if kind != "full":
            counters.shortened += 1
        if kind == "damped":
            counters.damped += 1
        costs.append(current_value)
        steps.append(_rms(scaled_step))
        relative_change = (previous_cost - current_value) / previous_cost if previous_cost else 0.0
        taken = np.abs(scaled_step / lin.scales)
        parameter_rtol = float(np.max(taken / np.maximum(np.abs(p[problem.free]), term.parameter_floor)))
        if parameter_rtol <= term.parameter_tolerance:
            status = IdentifyStatus.CONVERGED_STEP
            message = (
                f"converged: largest relative parameter change {parameter_rtol:.3g} <= parameter_tolerance "
                f"{term.parameter_tolerance:g} after {iteration} iterations (round-off floor)"
            )
            break
        if kind == "full" and step_small:
            status = IdentifyStatus.CONVERGED_STEP
            message = (
                f"converged: scaled step RMSE {gn_rmse:.3g} <= step_tolerance "
                f"{term.step_tolerance:g} after {iteration} iterations"
            )
            break
        if kind == "full" and relative_change <= term.residual_tolerance:
            status = IdentifyStatus.CONVERGED_RESIDUAL
            message = (
                f"converged: relative cost change {relative_change:.3g} <= "
                f"residual_tolerance {term.residual_tolerance:g} after {iteration} iterations"
            )
            break
    if status == IdentifyStatus.MAX_ITERATIONS:
        message = (
            f"reached max_iterations={term.max_iterations} without meeting a tolerance "
            f"(last scaled step RMSE {steps[-1]:.3g}, step_tolerance {term.step_tolerance:g})"
        )
    return _finish(
        problem, p, current, costs, steps, status, message,
        iterations=len(steps),
        n_evaluations=counters.evaluations,
    )


# --------------------------------------------------------------------------- #
# scipy.optimize.least_squares
# --------------------------------------------------------------------------- #

_SCIPY_STATUS = {
    0: IdentifyStatus.MAX_ITERATIONS,
    1: IdentifyStatus.CONVERGED_GRADIENT,
    2: IdentifyStatus.CONVERGED_RESIDUAL,
    3: IdentifyStatus.CONVERGED_STEP,
    4: IdentifyStatus.CONVERGED_STEP,
}


def _solve_scipy(problem: _Problem) -> IdentificationResult:
    settings = problem.settings
    options = settings.scipy
    counters = problem.counters
    p0 = problem.p_start
    start = problem.evaluate(p0)
    if not start.valid:
        return _finish(
            problem, p0.copy(), start, [], [], IdentifyStatus.INVALID_MODEL,
            "the model is invalid at p_start (predict returned valid=False); "
            "scipy was not called",
            iterations=0,
            n_evaluations=counters.evaluations,
        )
    lin = _Linearisation.of(start, problem.free, settings.singular_rtol)
    if lin.singular_message:
        return _finish(
            problem, p0.copy(), start, [start.cost], [], IdentifyStatus.SINGULAR,
            f"at p_start: {lin.singular_message}; scipy was not called",
            iterations=0,
            n_evaluations=counters.evaluations,
        )
    fill = options.invalid_residual_factor * (1.0 + np.max(np.abs(start.weighted_residuals)))
    cache: dict[bytes, _Evaluation] = {p0[problem.free].tobytes(): start}

    def evaluate(x: NDArray[np.float64]) -> _Evaluation:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            evaluation = problem.evaluate(problem.with_free(p0, x))
            counters.rejected += not evaluation.valid
            cache[key] = evaluation
        return cache[key]

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        evaluation = evaluate(x)
        if not evaluation.valid:
            return np.full(problem.n_measurements, fill)
        return -evaluation.weighted_residuals  # scipy's f = w (values - measured)

    def jac(x: NDArray[np.float64]) -> NDArray[np.float64]:
        evaluation = evaluate(x)
        if not evaluation.valid:
            return np.zeros((problem.n_measurements, problem.free.size))
        return evaluation.weighted_jacobian

    import scipy.optimize  # here, not at the top: importing it costs ~0.4 s of every command's start

    solution = scipy.optimize.least_squares(
        fun,
        p0[problem.free],
        jac=jac,
        method=options.method,
        loss=options.loss,
        f_scale=options.f_scale,
        x_scale="jac",
        ftol=options.ftol,
        xtol=options.xtol,
        gtol=options.gtol,
        max_nfev=options.max_nfev,
    )
    p = problem.with_free(p0, solution.x)
    final = evaluate(solution.x)
    if not final.valid:
        status = IdentifyStatus.INVALID_MODEL
        message = f"scipy stopped where the model is invalid: {solution.message}"
    else:
        status = _SCIPY_STATUS[solution.status]
        message = f"scipy least_squares ({options.method}, loss={options.loss}): {solution.message}"
    return _finish(
        problem, p, final, [start.cost, final.cost], [], status, message,
        iterations=max(int(solution.njev) - 1, 0),
        n_evaluations=int(solution.nfev),
    )


# --------------------------------------------------------------------------- #
# Result assembly: statistics at the solution
# --------------------------------------------------------------------------- #


def _finish(
    problem: _Problem,
    p: NDArray[np.float64],
    evaluation: _Evaluation,
    costs: list[float],
    steps: list[float],
    status: IdentifyStatus,
    message: str,
    *,
    iterations: int,
    n_evaluations: int,
) -> IdentificationResult:
    """Assemble the result with the covariance and conditioning at ``p``."""
    settings = problem.settings
    m, k = problem.n_measurements, problem.free.size
    covariance = np.full((k, k), np.nan)
    condition = np.nan
    sigma2 = np.nan
    if evaluation.valid:
        sigma2 = evaluation.cost / (m - k) if settings.covariance == "estimated" else 1.0
        lin = _Linearisation.of(evaluation, problem.free, settings.singular_rtol)
        if lin.singular_message:
            condition = np.inf
            if status > 0 or status == IdentifyStatus.MAX_ITERATIONS:
                status = IdentifyStatus.SINGULAR
                message = f"{message}; but at the solution: {lin.singular_message}"
        else:
            _, sv, vt = np.linalg.svd(lin.scaled, full_matrices=False)
            condition = float(sv[0] / sv[-1])
            v_over_s = vt.T / sv
            inv_scales = 1.0 / lin.scales
            # (J^T W J)^-1 = D^-1 V S^-2 V^T D^-1
            covariance = sigma2 * (inv_scales[:, None] * (v_over_s @ v_over_s.T) * inv_scales)
    standard_errors = np.zeros(p.shape[0])
    standard_errors[problem.free] = np.sqrt(np.diag(covariance))
    counters = problem.counters
    return IdentificationResult(
        p=p,
        free=problem.free.copy(),
        success=bool(status > 0),
        status=status,
        message=message,
        method=settings.method,
        iterations=iterations,
        n_evaluations=n_evaluations,
        cost=float(evaluation.cost),
        cost_history=np.asarray(costs, dtype=float),
        step_rmse_history=np.asarray(steps, dtype=float),
        rejected_trials=counters.rejected,
        shortened_steps=counters.shortened,
        damped_steps=counters.damped,
        residuals=evaluation.residuals,
        residual_rms=_rms(evaluation.residuals),
        weighted_residual_rms=_rms(evaluation.weighted_residuals),
        sigma2=float(sigma2),
        covariance=covariance,
        standard_errors=standard_errors,
        condition_number=float(condition),
    )

"""Calibration from recorded data: kinematics, sensor bias, tool mass and centre of gravity.

A real F/T sensor reads ``w = w_gravity(q, p) + b``: the gravity wrench of the
model (Eqs. 17–22) plus a constant bias ``b`` (6 offsets, N and N·m), absent from
the paper. wrenchcal identifies the robot's identifiable parameters jointly with
``b``, the tool's mass ``m`` and its centre of gravity, as follows.

1. **Samples → configurations.** Within each configuration, samples further than
   ``sample_outlier_mads`` scaled MADs from the configuration's median on any axis
   are dropped (a touch, a cable tug); the rest are averaged. The sensor's noise per
   axis is the pooled within-configuration standard deviation; the averaged
   wrench of a configuration with ``c`` samples has ``σ/√c``. With one sample per
   configuration the noise is estimated from the fit's residuals instead.
2. **Parameters.** The identifiable set of the augmented model ``(p, b)`` is found
   from the Jacobian (paper §4.1) on a reference pool of the robot's workspace.
   The gravity wrench sees the tool's lever arm only as ``p_G − p_S``; on that exact
   tie (the robot's ``tie_preference``) wrenchcal keeps the centre of gravity ``p_G``
   and leaves the sensor's position at its drawing value, since a tool changes and a
   sensor mounting does not — and because ``p_S`` also places the tool centre,
   moving it to absorb a CoG error would spoil the positions. The data must identify that set: a rank-deficient problem
   is an error, never a silent fit.
3. **Robust fit.** A weighted Gauss–Newton fit from the start values, then
   a fit with a soft-L1 loss on the residuals weighted by ``1/σ``, started
   there (scipy's robust objective, minimised by Gauss–Newton on rescaled rows:
   :mod:`wrenchcal.identify`; where that does not converge in its 100
   iterations, as on a recording the model is far from explaining, by
   ``scipy.optimize.least_squares``, whose trust region copes better); then each configuration's squared standardised
   residual ``Σ (r/σ)²`` is compared with the χ²(6) quantile ``outlier_quantile``.
   Flagged configurations are reported and, by default, left out of a final
   weighted Gauss–Newton fit (linear loss), whose covariance
   ``σ̂² (JᵀWJ)⁻¹`` (``σ̂²`` the reduced χ², so a wrong noise model widens the
   intervals) gives the standard errors, 95% intervals (Student t) and
   correlations.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import CalibrationFailed, InputError
from wrenchcal.identify import IdentificationResult, IdentifySettings, Prediction, ScipySettings, identify
from wrenchcal.jacobian import robot_identifiability
from wrenchcal.plausibility import Finding
from wrenchcal.recording import Recording
from wrenchcal.robots.base import WRENCH_COLUMNS, Robot
from wrenchcal.tool_orientation import cog_in_sensor_frame
from wrenchcal.scaling import DEFAULT_RANK_RTOL, column_norms, numerical_rank, scaled_inverse, singular_values
from wrenchcal.verdict import Verdict
from wrenchcal.workspace import ConfigurationPool

Array = NDArray[np.float64]

#: A configuration with at least this many samples whose channel never changes is frozen (or saturated).
FROZEN_MIN_SAMPLES = 3

#: Names of the six bias parameters, in the order of the wrench.
BIAS_NAMES: tuple[str, ...] = tuple(f"bias_{c}" for c in WRENCH_COLUMNS)


@dataclass(frozen=True)
class CalibrateSettings:
    """Settings of :func:`calibrate`.

    Attributes
    ----------
    sample_outlier_mads : float
        A sample further than this many scaled MADs (1.4826·MAD ≈ σ for normal
        noise) from its configuration's median on any axis is dropped.
    min_samples_to_filter : int
        Configurations with fewer samples are not filtered (their MAD means
        little); nor is one where the filter would drop more than half.
    robust_loss : str
        Loss of the robust fit (as ``scipy.optimize.least_squares`` defines
        them; minimised by :func:`wrenchcal.identify.identify`'s Gauss–Newton
        on rows rescaled for the loss): 'soft_l1', 'huber', 'cauchy', 'arctan' or 'linear'.
    robust_scale : float
        ``f_scale`` of the robust loss, in units of σ.
    outlier_quantile : float
        χ²(6) quantile above which a configuration is flagged.
    exclude_flagged : bool
        Leave flagged configurations out of the final fit.
    reference_pool : int
        Configurations of the reference pool for the identifiable set.
    seed : int
        Seed of the reference pool.
    """

    sample_outlier_mads: float = 5.0
    min_samples_to_filter: int = 5
    robust_loss: str = "soft_l1"
    robust_scale: float = 3.0
    outlier_quantile: float = 0.999
    exclude_flagged: bool = True
    reference_pool: int = 2000
    seed: int = 0


@dataclass(frozen=True)
class PreparedData:
    """Recorded samples reduced to one averaged wrench per configuration.

    Attributes
    ----------
    config_ids : tuple of str
    q : ndarray, shape (n, n_joints)
        Joints, SI.
    wrench : ndarray, shape (n, 6)
        Mean of the kept samples, N and N·m.
    sigma_mean : ndarray, shape (n, 6) or None
        Noise of each mean (pooled σ / √count); None with one sample per configuration.
    sigma : ndarray, shape (6,) or None
        Pooled within-configuration noise of one sample per axis.
    counts : ndarray of int, shape (n,)
        Samples kept per configuration.
    dropped : ndarray of int, shape (n,)
        Samples dropped as outliers per configuration.
    frozen : ndarray of bool, shape (n, 6), or None
        Channels whose samples do not vary at all within a configuration of at
        least :data:`FROZEN_MIN_SAMPLES` samples (a frozen or saturated channel).
    excluded : ndarray of bool, shape (n,), or None
        Configurations left out of the fit: those with a frozen channel, when
        fewer than half are (more is a frozen sensor: kept, and the verdict is
        ``inconsistent``).
    """

    config_ids: tuple[str, ...]
    q: Array
    wrench: Array
    sigma_mean: Array | None
    sigma: Array | None
    counts: NDArray[np.int_]
    dropped: NDArray[np.int_]
    frozen: NDArray[np.bool_] | None = None
    excluded: NDArray[np.bool_] | None = None


def prepare(recording: Recording, robot: Robot, settings: CalibrateSettings = CalibrateSettings()) -> PreparedData:
    """Check the recording against the robot and average its samples per configuration.

    Raises
    ------
    InputError
        If a configuration is invalid for the robot at nominal parameters.
    """
    valid = robot.forward(recording.q).valid
    if not np.all(valid):
        bad = [recording.config_ids[k] for k in np.flatnonzero(~valid)]
        raise InputError(f"{len(bad)} invalid configuration(s) for robot {robot.name} (mechanism cannot close or outside the limits): {', '.join(bad[:5])}")
    n = len(recording.config_ids)
    wrench = np.empty((n, 6))
    counts = np.zeros(n, dtype=int)
    dropped = np.zeros(n, dtype=int)
    frozen = np.zeros((n, 6), dtype=bool)
    kept_samples: list[Array] = []
    for k in range(n):
        samples = recording.wrench[recording.sample_config == k]
        keep = samples
        if len(samples) >= FROZEN_MIN_SAMPLES:
            frozen[k] = np.ptp(samples, axis=0) == 0.0
        if len(samples) >= settings.min_samples_to_filter:
            median = np.median(samples, axis=0)
            mad = 1.4826 * np.median(np.abs(samples - median), axis=0)
            far = np.abs(samples - median) > settings.sample_outlier_mads * np.where(mad > 0, mad, np.inf)
            kept = samples[~np.any(far, axis=1)]
            if 2 * len(kept) >= len(samples):  # a filter that drops most samples is not finding spikes
                keep = kept
        counts[k], dropped[k] = len(keep), len(samples) - len(keep)
        wrench[k] = keep.mean(axis=0)
        kept_samples.append(keep)
    frozen_pose = np.any(frozen, axis=1)
    excluded = frozen_pose if 0 < frozen_pose.sum() < 0.5 * n else None
    residual_sq = np.zeros(6)
    dof = 0
    for k, keep in enumerate(kept_samples):
        if len(keep) > 1 and not frozen_pose[k]:
            residual_sq += np.sum((keep - wrench[k]) ** 2, axis=0)
            dof += len(keep) - 1
    frozen_out = frozen if np.any(frozen) else None
    if dof == 0:
        return PreparedData(recording.config_ids, recording.q, wrench, None, None, counts, dropped, frozen_out, excluded)
    sigma = np.sqrt(residual_sq / dof)
    if np.any(sigma <= 0):
        raise InputError("the recorded wrench does not vary within any configuration on some axis: cannot estimate the sensor noise")
    return PreparedData(recording.config_ids, recording.q, wrench, sigma / np.sqrt(counts)[:, None], sigma, counts, dropped, frozen_out, excluded)


@dataclass(frozen=True)
class CalibrationOutcome:
    """The result of :func:`calibrate`.

    Attributes
    ----------
    p : ndarray, shape (P,)
        Calibrated robot parameters, SI (non-identified ones at their start value).
    bias : ndarray, shape (6,)
        Sensor bias, N and N·m.
    names : tuple of str
        Names of the augmented vector ``(p, bias)``.
    free : ndarray of int
        Identified entries of the augmented vector.
    standard_errors : ndarray, shape (P + 6,)
        0 for entries not identified.
    interval_95 : ndarray, shape (P + 6, 2)
        95% confidence interval of each entry (equal bounds when not identified).
    correlations : list of (str, str, float)
        The strongest correlations between identified entries, by |ρ|.
    covariance : ndarray, shape (k, k)
        Covariance of the identified entries, SI.
    residuals : ndarray, shape (n, 6)
        Measured − predicted mean wrench per configuration, N and N·m.
    standardised : ndarray, shape (n,)
        ``Σ (r/σ)²`` per configuration.
    flagged : ndarray of bool, shape (n,)
        Configurations flagged as outliers.
    used : ndarray of bool, shape (n,)
        Configurations in the final fit.
    result : IdentificationResult
        The final fit.
    noise_sigma : ndarray, shape (6,)
        Noise of one sample per axis used for the weights (estimated from residuals
        when the recording has one sample per configuration).
    inflation : ndarray, shape (2,)
        Factor (≥ 1) applied to the noise of forces and of torques for the errors
        that vary between configurations but not within them.
    identifiable : ndarray of int
        The entries of ``(p, bias)`` the data identify on their own (the rank
        analysis); ``free`` is what the fit estimated (with a prior, more).
    prior_sigma : ndarray, shape (P + 6,), or None
        The prior's σ (None: a plain least-squares fit).
    start : ndarray, shape (P + 6,)
        The prior's centre: the drawing (start parameters, bias 0).
    effective_parameters : float
        ``k_eff``, the number of parameters the data determine (``len(free)`` without a prior).
    sigma_eff : ndarray, shape (n, 6)
        The noise of each configuration's mean wrench used in the final weights, N and N·m.
    correlation : ndarray, shape (k, k)
        Correlation matrix of the entries ``free``.
    """

    p: Array
    bias: Array
    names: tuple[str, ...]
    free: NDArray[np.intp]
    standard_errors: Array
    interval_95: Array
    correlations: list[tuple[str, str, float]]
    covariance: Array
    residuals: Array
    standardised: Array
    flagged: NDArray[np.bool_]
    used: NDArray[np.bool_]
    result: IdentificationResult
    noise_sigma: Array
    inflation: Array
    identifiable: NDArray[np.intp]
    prior_sigma: Array | None
    start: Array
    effective_parameters: float
    sigma_eff: Array
    correlation: Array

    @property
    def kinematic_free(self) -> NDArray[np.intp]:
        """Identified robot parameters (indices into ``p``)."""
        return self.free[self.free < len(self.p)]

    @property
    def status(self) -> str:
        """How the final fit stopped: the name of its :class:`~wrenchcal.identify.IdentifyStatus` (``CONVERGED_STEP``, …)."""
        return self.result.status.name

    @property
    def success(self) -> bool:
        """True when the final fit converged (a fit that does not raises :class:`CalibrationFailed`)."""
        return bool(self.result.success)

    @property
    def message(self) -> str:
        """One line from the final fit: why it stopped."""
        return self.result.message

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary in SI: status, the identified entries with standard errors, bias, flags.

        The calibrated parameter file (file units) is :meth:`RecordingCalibration.as_dict`.
        """
        return {
            "status": self.status,
            "success": self.success,
            "message": self.message,
            "iterations": int(self.result.iterations),
            "identified": {self.names[j]: {"value": float(np.concatenate([self.p, self.bias])[j]), "standard_error": float(self.standard_errors[j])} for j in self.free},
            "sensor_bias": [float(v) for v in self.bias],
            "configurations_used": int(self.used.sum()),
            "flagged": [int(k) for k in np.flatnonzero(self.flagged)],
            "noise_sigma_per_sample": [float(v) for v in self.noise_sigma],
        }


# CalibrationFailed (exit status 3) lives in wrenchcal.errors; it stays importable from here.


def augmented_predictor(robot: Robot, q: Array):
    """``predict(x)`` for ``x = (p, bias)``: stacked ``wrench(q, p) + bias`` and its Jacobian."""
    n_params = len(robot.params)

    def predict(x: Array) -> Prediction:
        result = robot.jacobians(q, x[:n_params])
        values = (result.forward.wrench + x[n_params:]).reshape(-1)
        jac = np.concatenate([result.d_wrench, np.broadcast_to(np.eye(6), (q.shape[0], 6, 6))], axis=2).reshape(-1, n_params + 6)
        return Prediction(values, jac, bool(np.all(result.forward.assembled)))

    return predict


def nominal_augmented_jacobian(robot: Robot, q: Array) -> Array:
    """:func:`augmented_predictor`'s Jacobian at the nominal parameters and zero bias, shape ``(N, 6, P + 6)``.

    Bit for bit the same, without the positions and wrench values the predictor
    also computes (:meth:`~wrenchcal.robots.base.GravityRobot.wrench_jacobians`:
    2–3× faster on a 40,000-configuration pool): the pools' design blocks need the
    derivatives only.
    """
    _, d_wrench = robot.wrench_jacobians(q, robot.params.nominal)
    n_params = d_wrench.shape[2]
    out = np.empty((q.shape[0], 6, n_params + 6))  # C order, as the predictor's (sums over it run in the same order)
    out[:, :, :n_params] = d_wrench
    out[:, :, n_params:] = np.eye(6)
    return out


#: What ``calibrate --fit`` identifies: everything the data can identify, or the payload only.
FIT_CHOICES: tuple[str, ...] = ("all", "payload")


@dataclass(frozen=True)
class ParameterSelection:
    """The entries of ``(p, bias)`` a calibration fits, and why the others stay.

    Attributes
    ----------
    free : ndarray of int
        Indices into ``(p, bias)`` of the fitted entries.
    fit : {"all", "payload"}
    fixed : dict of str to str
        Every entry left at its start value (by name) → the reason: a physical
        one from :func:`wrenchcal.explain.explain_eliminated` where the wrench
        cannot see it, ``"fixed by --fit payload"`` where the user fixed it.
    """

    free: NDArray[np.intp]
    fit: str
    fixed: dict[str, str]


def _payload_candidates(robot: Robot) -> list[int]:
    """Indices into ``(p, bias)`` of the payload fit: mass, centre of gravity, mounting tilt, the six biases."""
    from wrenchcal.robots.core import CENTRE_OF_GRAVITY, MASS, MOUNTING_ROTATION

    names = (MASS, *CENTRE_OF_GRAVITY, *MOUNTING_ROTATION)
    n_params = len(robot.params)
    return [robot.params.index[name] for name in names if name in robot.params.index] + list(range(n_params, n_params + 6))


def select_parameters(robot: Robot, settings: CalibrateSettings, fit: str = "all", explain: bool = True) -> ParameterSelection:
    """The identifiable entries of ``(p, bias)`` over a reference pool of the robot's workspace.

    ``fit="all"`` analyses every parameter; ``fit="payload"`` only the tool's mass
    and centre of gravity, the mounting's orientation and the six biases (the
    kinematics stay at their start values). Exact ties are broken by the robot's
    ``tie_preference`` (keep the sensor position, identify the centre of gravity).
    With ``explain`` every parameter left out gets its reason (about a second).
    The result is kept in the pool cache (:mod:`wrenchcal.cache`), keyed by the
    robot, ``fit``, ``explain`` and the reference pool's size and seed.

    Raises
    ------
    ValueError
        For an unknown ``fit``.
    CalibrationFailed
        If a sensor bias is not identifiable over the pool: the robot's poses
        hardly turn gravity in the sensor frame (a single vertical joint), so a
        constant wrench is as well explained by the tool, the mounting or the
        mass as by the bias, and nothing the fit returned could be trusted.
    """
    from wrenchcal.cache import cached

    if fit not in FIT_CHOICES:
        raise ValueError(f"fit must be one of {', '.join(FIT_CHOICES)}, got {fit!r}")

    def compute() -> dict[str, NDArray[Any]]:
        selection = _select_parameters(robot, settings, fit, explain)
        return {"free": selection.free.astype(np.int64), "fixed_names": np.array(list(selection.fixed), dtype=str), "fixed_reasons": np.array(list(selection.fixed.values()), dtype=str)}

    arrays = cached("selection", robot, {"fit": fit, "explain": explain, "reference_pool": settings.reference_pool, "seed": settings.seed}, compute, {"robot": robot.name, "fit": fit})
    fixed = {str(name): str(reason) for name, reason in zip(arrays["fixed_names"], arrays["fixed_reasons"])}
    return ParameterSelection(arrays["free"].astype(np.intp), fit, fixed)


def _select_parameters(robot: Robot, settings: CalibrateSettings, fit: str, explain: bool) -> ParameterSelection:
    """:func:`select_parameters`, computed."""
    from wrenchcal.explain import explain_eliminated
    from wrenchcal.cache import make_pools

    whole, _ = make_pools(robot, settings.reference_pool, np.random.default_rng(settings.seed))
    jac = nominal_augmented_jacobian(robot, whole.q).reshape(-1, len(robot.params) + 6)
    names = robot.params.names + BIAS_NAMES
    columns = list(range(len(names))) if fit == "all" else _payload_candidates(robot)
    kept_names = tuple(names[c] for c in columns)
    ident = robot_identifiability(robot, jac[:, columns], kept_names)
    free = np.array(sorted(columns[k] for k in ident.identifiable), dtype=np.intp)
    n_params = len(robot.params)
    hidden_bias = [BIAS_NAMES[b] for b in range(6) if n_params + b in columns and n_params + b not in free]
    if hidden_bias:  # a constant wrench the model explains as well: every pose sees gravity from about one direction
        raise CalibrationFailed(
            f"{robot.name}: its poses do not turn the sensor against gravity enough to tell the bias of "
            f"{', '.join(name.removeprefix('bias_') for name in hidden_bias)} from the tool and its mounting"
        )
    fixed: dict[str, str] = {}
    if explain:
        full = dataclasses.replace(
            ident,
            identifiable=tuple(columns[k] for k in ident.identifiable),
            eliminated=tuple(dataclasses.replace(e, index=columns[e.index]) for e in ident.eliminated),
        )
        fixed = explain_eliminated(robot, whole.q, full, names, configurations=200)
    for k, name in enumerate(names):
        if k not in columns:
            fixed[name] = "fixed by --fit payload (the kinematics keep their start values)"
    return ParameterSelection(free, fit, {name: fixed[name] for name in names if name in fixed})


def identifiable_set(robot: Robot, settings: CalibrateSettings) -> NDArray[np.intp]:
    """Identifiable entries of ``(p, bias)`` over a reference pool (:func:`select_parameters` with ``fit="all"``)."""
    return select_parameters(robot, settings, "all", explain=False).free


def calibrate(
    robot: Robot,
    data: PreparedData,
    p_start: Array | None = None,
    settings: CalibrateSettings = CalibrateSettings(),
    free: NDArray[np.intp] | None = None,
    prior_sigma: Array | None = None,
    fitted: NDArray[np.intp] | None = None,
    prior_centre: Array | None = None,
) -> CalibrationOutcome:
    """Identify ``(p, bias)`` from prepared data (see the module docstring).

    ``free`` (indices into ``(p, bias)``) skips :func:`identifiable_set` when the
    caller already has it. With ``prior_sigma`` the fit is maximum a posteriori
    (:mod:`wrenchcal.priors`): the entries ``fitted`` (default ``free``) are
    estimated with one extra residual row each, ``(start_j − x_j)/σ_j``, and
    the covariance is the posterior's, ``(J_dᵀ W J_d / s² + Λ)⁻¹`` with
    ``Λ = diag(σ⁻²)`` and ``s²`` the data's reduced χ² over
    ``n_data − k_eff`` degrees of freedom (``k_eff = tr(A (A + Λ)⁻¹)``,
    ``A = J_dᵀ W J_d``, the number of parameters the data determine); the prior
    is centred on ``prior_centre`` (``(P + 6,)``, default the start, bias 0).
    Without a prior the fit estimates ``free`` only. Configurations
    ``data.excluded`` (frozen channels) are left out like flagged ones.

    Raises
    ------
    InputError
        Fewer configurations than the identifiable entries need.
    CalibrationFailed
        The data's Jacobian is rank-deficient for the identifiable set, or a fit
        did not converge.
    """
    n_params = len(robot.params)
    names = robot.params.names + BIAS_NAMES
    free = identifiable_set(robot, settings) if free is None else np.asarray(free, dtype=np.intp)
    fit_set = free if (prior_sigma is None or fitted is None) else np.asarray(fitted, dtype=np.intp)
    n = data.q.shape[0]
    if n * 6 <= len(free):
        # too few configurations is a rank deficiency like any other: exit status 3, as for 6–12 poses that do not identify
        raise CalibrationFailed(f"rank-deficient: {n} configurations cannot identify {len(free)} parameters (kinematics, bias, mass, centre of gravity): record at least {len(free) // 6 + 1}, better {len(free)}")
    start = np.concatenate([robot.params.nominal if p_start is None else p_start, np.zeros(6)])
    centre = start.copy() if prior_centre is None else np.asarray(prior_centre, dtype=float)
    predict = augmented_predictor(robot, data.q)
    check = predict(start)
    if not check.valid:
        closed = robot.forward(data.q, start[:n_params]).assembled
        bad = [data.config_ids[k] for k in np.flatnonzero(~closed)]
        raise InputError(f"the start parameters cannot assemble {len(bad)} configuration(s): {', '.join(bad[:5])}")
    _check_rank(check.jacobian[:, free], f"these {n} configurations do not identify the {len(free)} parameters")
    def fit(q_rows: NDArray[np.bool_], x0: Array, sigma: Array, method: IdentifySettings = IdentifySettings()) -> IdentificationResult:
        """One fit of the rows ``q_rows`` from ``x0``, the data weighted by ``1/sigma`` (plus the prior rows)."""
        rows_predict = predict if np.all(q_rows) else augmented_predictor(robot, data.q[q_rows])
        y, w = data.wrench[q_rows].reshape(-1), 1.0 / sigma[q_rows].reshape(-1)
        if prior_sigma is None:
            return identify(rows_predict, y, x0, fit_set, weights=w, settings=method)
        return identify(_with_prior(rows_predict, fit_set), np.concatenate([y, centre[fit_set]]), x0, fit_set, weights=np.concatenate([w, 1.0 / prior_sigma[fit_set]]), settings=method)

    every = np.ones(n, dtype=bool)
    if data.sigma_mean is not None:
        sigma_mean = data.sigma_mean
    else:
        # one sample per configuration: a first fit with the data unweighted (N, N·m; with the
        # prior's rows, which steady a fit of few poses), then the noise from its residuals,
        # robustly (scaled MAD)
        first = fit(every, start, np.ones((n, 6)))
        if not first.success:
            raise CalibrationFailed(f"did not converge: {first.message}")
        mad = 1.4826 * np.median(np.abs(first.residuals[: n * 6].reshape(n, 6)), axis=0) * np.sqrt(6 * n / (6 * n - len(free)))
        sigma_mean = np.broadcast_to(np.maximum(mad, np.finfo(float).tiny), (n, 6)).copy()

    plain = fit(every, start, sigma_mean)
    if not plain.success:
        raise CalibrationFailed(f"did not converge: {plain.message}")
    robust_settings = IdentifySettings(loss=settings.robust_loss, f_scale=settings.robust_scale)  # type: ignore[arg-type]  # robust_loss is a str: IdentifySettings checks it against the losses
    fallback_settings = IdentifySettings(method="scipy", scipy=ScipySettings(loss=settings.robust_loss, f_scale=settings.robust_scale))  # type: ignore[arg-type]

    def robust_fit(x0: Array, sigma: Array) -> IdentificationResult:
        """The robust fit; scipy's trust region where the Gauss–Newton line search does not converge (a model far from the data)."""
        result = fit(every, x0, sigma, robust_settings)
        return result if result.success else fit(every, x0, sigma, fallback_settings)

    robust = robust_fit(plain.p, sigma_mean)
    if not robust.success:
        raise CalibrationFailed(f"robust fit did not converge: {robust.message}")
    # errors that repeat within a configuration but not across them (deflection,
    # hysteresis, temperature) are not in the within-configuration noise: inflate
    # σ per group (forces, torques) by the median standardised residual of the
    # robust fit, never below 1, and fit again
    residual = robust.residuals[: n * 6].reshape(n, 6) / sigma_mean
    half = _chi2_quantile(0.5, 3)
    inflation = np.array([max(1.0, float(np.sqrt(np.median(np.sum(residual[:, g] ** 2, axis=1)) / half))) for g in (slice(0, 3), slice(3, 6))])
    sigma_eff = sigma_mean * np.repeat(inflation, 3)
    if np.any(inflation > 1.0):
        robust = robust_fit(robust.p, sigma_eff)
        if not robust.success:
            raise CalibrationFailed(f"robust fit did not converge: {robust.message}")
    standardised = np.sum((robust.residuals[: n * 6].reshape(n, 6) / sigma_eff) ** 2, axis=1)
    flagged = standardised > _chi2_quantile(settings.outlier_quantile, 6)
    used = ~flagged if settings.exclude_flagged else np.ones(n, dtype=bool)
    if data.excluded is not None:
        used &= ~data.excluded
    flagged_ids = ", ".join(data.config_ids[k] for k in np.flatnonzero(flagged)[:8])
    if used.sum() * 6 <= len(free):
        raise CalibrationFailed(f"{int(flagged.sum())} of {n} configurations flagged as outliers ({flagged_ids}): too few left to calibrate")
    final_predict = augmented_predictor(robot, data.q[used])
    _check_rank(
        final_predict(robust.p).jacobian[:, free],
        f"without the {int(flagged.sum())} flagged configuration(s) ({flagged_ids}) the other {int(used.sum())} do not identify the {len(free)} parameters "
        "(--keep-outliers keeps them)",
    )
    final = fit(used, robust.p, sigma_eff, IdentifySettings(covariance="estimated"))
    if not final.success:
        raise CalibrationFailed(f"final fit did not converge: {final.message}")
    residuals = data.wrench - (predict(final.p).values.reshape(n, 6))
    standardised = np.sum((residuals / sigma_eff) ** 2, axis=1)
    if prior_sigma is None:
        cov, effective = final.covariance, float(len(fit_set))
        se = final.standard_errors
    else:
        jac = final_predict(final.p).jacobian[:, fit_set] / sigma_eff[used].reshape(-1, 1)
        chi2 = float(np.sum((residuals[used] / sigma_eff[used]) ** 2))
        cov, effective = _posterior_covariance(jac, chi2, prior_sigma[fit_set])
        se = np.zeros(n_params + 6)
        se[fit_set] = np.sqrt(np.diag(cov))
    dof = max(int(used.sum()) * 6 - int(round(effective)), 1)
    from scipy import special

    t = float(special.stdtrit(dof, 0.975))
    interval = np.column_stack([final.p - t * se, final.p + t * se])
    sd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd, sd)
    pairs = [(names[fit_set[a]], names[fit_set[b]], float(corr[a, b])) for a in range(len(fit_set)) for b in range(a + 1, len(fit_set))]
    pairs.sort(key=lambda item: -abs(item[2]))
    noise = data.sigma if data.sigma is not None else sigma_mean[0]
    return CalibrationOutcome(
        p=final.p[:n_params], bias=final.p[n_params:], names=names, free=fit_set, standard_errors=se, interval_95=interval,
        correlations=pairs[:10], covariance=cov, residuals=residuals, standardised=standardised, flagged=flagged, used=used,
        result=final, noise_sigma=np.asarray(noise, dtype=float), inflation=inflation,
        identifiable=free, prior_sigma=prior_sigma, start=centre, effective_parameters=effective,
        sigma_eff=sigma_eff, correlation=corr,
    )


def _with_prior(predict: Callable[[Array], Prediction], fitted: NDArray[np.intp]) -> Callable[[Array], Prediction]:
    """``predict`` with one more row per entry of ``fitted``: the entry itself (the prior's rows, measured = the prior's centre)."""

    def predict_with_prior(x: Array) -> Prediction:
        prediction = predict(x)
        rows = np.zeros((len(fitted), x.shape[0]))
        rows[np.arange(len(fitted)), fitted] = 1.0
        return Prediction(np.concatenate([prediction.values, x[fitted]]), np.vstack([prediction.jacobian, rows]), prediction.valid)

    return predict_with_prior


def _posterior_covariance(weighted_jacobian: Array, chi2: float, prior_sigma: Array) -> tuple[Array, float]:
    """The posterior covariance ``(A/s² + Λ)⁻¹`` and ``k_eff`` (see :func:`calibrate`).

    Parameters
    ----------
    weighted_jacobian : ndarray, shape (M, k)
        ``diag(1/σ) J_d`` of the data rows, at the estimate.
    chi2 : float
        ``Σ (r/σ)²`` of the data rows.
    prior_sigma : ndarray, shape (k,)
    """
    a = weighted_jacobian.T @ weighted_jacobian
    precision = np.diag(prior_sigma**-2.0)
    effective = float(np.trace(a @ scaled_inverse(a + precision)))
    s2 = chi2 / max(weighted_jacobian.shape[0] - effective, 1.0)
    return scaled_inverse(a / s2 + precision), effective


def _chi2_quantile(probability: float, dof: int) -> float:
    """Quantile of the χ² distribution (``scipy.stats.chi2.ppf``, without importing scipy.stats: ~1 s)."""
    from scipy import special

    return float(2.0 * special.gammaincinv(0.5 * dof, probability))


def _check_rank(jacobian: Array, what: str) -> None:
    """Raise :class:`CalibrationFailed` (``rank-deficient: <what>``) if the column-scaled ``jacobian`` is singular."""
    norms = column_norms(jacobian)
    if np.any(norms == 0):
        raise CalibrationFailed(f"rank-deficient: {what} (a parameter has no effect on these data)")
    sv = singular_values(jacobian / norms)  # Eq. 27
    if numerical_rank(sv, DEFAULT_RANK_RTOL) < sv.shape[0]:
        raise CalibrationFailed(
            f"rank-deficient: {what} (scaled condition number {sv[0] / max(sv[-1], 1e-300):.3g}); record more, and more varied, orientations (wrenchcal plan)"
        )


def outcome_document(
    robot: Robot,
    outcome: CalibrationOutcome,
    data: PreparedData,
    data_name: str,
    predicted: dict[str, Array],
    selection: ParameterSelection | None = None,
    verdict: Verdict | None = None,
    belief: CalibrationOutcome | None = None,
) -> dict:
    """The calibrated parameter file's optional entries (file units) for ``io.write_parameters``.

    ``predicted`` maps pool names to the predicted RMS position error per
    configuration (m); ``selection`` adds ``calibration.fit`` and
    ``calibration.not_identified`` (file key → why it kept its start value);
    ``verdict`` adds ``calibration.verdict``, ``verdict_reason``,
    ``verdict_details`` and ``plausibility``; ``belief`` (the posterior, the
    outcome itself with a prior) adds ``calibration.prior`` (every entry's
    drawing value, prior σ, posterior σ and whether the data informed it).
    """
    spec = robot.params
    n_params = len(spec)
    keys = spec.file_keys + BIAS_NAMES
    factor = np.concatenate([spec.si_to_file_factor(), np.ones(6)])
    x = np.concatenate([outcome.p, outcome.bias])
    free = set(outcome.free.tolist())
    intervals = {keys[j]: [float(outcome.interval_95[j, 0] * factor[j]), float(outcome.interval_95[j, 1] * factor[j])] for j in sorted(free)}
    names = spec.names
    names_all = names + BIAS_NAMES
    cog_sensor = cog_in_sensor_frame(robot, outcome.p)
    m_index = names.index("m")
    result = outcome.result
    dof = max(int(outcome.used.sum()) * 6 - int(round(outcome.effective_parameters)), 1)
    chi2 = float(np.sum((outcome.residuals[outcome.used] / outcome.sigma_eff[outcome.used]) ** 2))
    return {
        "sensor_bias": {c: float(v) for c, v in zip(WRENCH_COLUMNS, outcome.bias)},
        "sensor_bias_standard_errors": {c: float(v) for c, v in zip(WRENCH_COLUMNS, outcome.standard_errors[n_params:])},
        "intervals_95": intervals,
        "calibration": {
            "data": data_name,
            "status": result.status.name,
            "message": result.message,
            "iterations": int(result.iterations),
            "configurations": len(data.config_ids),
            "configurations_used": int(outcome.used.sum()),
            "flagged": [data.config_ids[k] for k in np.flatnonzero(outcome.flagged)],
            "samples": int(data.counts.sum() + data.dropped.sum()),
            "samples_dropped": int(data.dropped.sum()),
            "noise_sigma_per_sample": [float(v) for v in outcome.noise_sigma],
            "reduced_chi2": chi2 / dof,
            "identified": [keys[j] for j in sorted(outcome.identifiable.tolist())],
            "strongest_correlations": [[a if a in BIAS_NAMES else spec.file_keys[spec.index[a]], b if b in BIAS_NAMES else spec.file_keys[spec.index[b]], r] for a, b, r in outcome.correlations],
            "tool": {
                "mass_kg": float(x[m_index]),
                "mass_standard_error_kg": float(outcome.standard_errors[m_index]),
                "cog_sensor_frame_mm": [float(v) for v in cog_sensor * 1e3],
            },
            "noise_inflation": {"force": float(outcome.inflation[0]), "torque": float(outcome.inflation[1])},
            **(
                {}
                if selection is None
                else {
                    "fit": selection.fit,
                    "not_identified": {keys[names_all.index(name)]: why for name, why in selection.fixed.items()},
                }
            ),
            "predicted_position_rms_mm": {
                name: {"rms": float(np.sqrt(np.mean(v**2)) * 1e3), "max": float(np.max(v) * 1e3)} for name, v in predicted.items()
            },
            "effective_parameters": float(outcome.effective_parameters),
            "consistency": _consistency(outcome, data),
            "poses": {"columns": list(robot.joints.columns), "config_id": list(data.config_ids), "joints": (data.q / robot.joints.to_si).tolist()},
            "covariance": {"keys": [keys[j] for j in outcome.free], "matrix": (outcome.covariance * np.outer(factor[outcome.free], factor[outcome.free])).tolist()},
            **({} if verdict is None else _verdict_entries(verdict)),
            **({} if belief is None else {"prior": _prior_entries(keys, factor, outcome, belief)}),
        },
    }


def _verdict_entries(verdict: Verdict) -> dict[str, Any]:
    """``calibration.verdict``, ``verdict_reason``, ``verdict_details`` and ``plausibility``."""
    from wrenchcal.verdict import IMPROVES_PROBABILITY

    return {
        "verdict": verdict.verdict,
        "verdict_reason": verdict.reason,
        "verdict_details": {
            "improves_probability": IMPROVES_PROBABILITY,
            "target_configurations": VERDICT_CONFIGURATIONS,
            "quantities": {q.name: q.as_dict() for q in verdict.quantities},
        },
        "plausibility": [f.as_dict() for f in verdict.findings],
    }


#: The data informed an entry when its posterior σ is below this share of its prior σ.
INFORMED_RATIO = 0.5


def _prior_entries(keys: tuple[str, ...], factor: Array, outcome: CalibrationOutcome, belief: CalibrationOutcome) -> dict[str, Any]:
    """``calibration.prior``: was the fit MAP, and per entry (file units) the drawing, prior σ, posterior σ, informed."""
    assert belief.prior_sigma is not None
    posterior = np.zeros(len(keys))
    posterior[belief.free] = np.sqrt(np.diag(belief.covariance))
    fitted = np.zeros(len(keys), dtype=bool)
    fitted[belief.free] = True
    ratio = np.where(fitted, posterior / belief.prior_sigma, 1.0)
    return {
        "used": outcome.prior_sigma is not None,
        "informed_ratio": INFORMED_RATIO,
        "informed_by_data": [keys[j] for j in range(len(keys)) if fitted[j] and ratio[j] < INFORMED_RATIO],
        "parameters": {
            keys[j]: {
                "drawing": float(belief.start[j] * factor[j]),
                "prior_sigma": float(belief.prior_sigma[j] * factor[j]),
                "posterior_sigma": float((posterior[j] if fitted[j] else belief.prior_sigma[j]) * factor[j]),
                "posterior_to_prior": float(ratio[j]),
            }
            for j in range(len(keys))
        },
    }


def _consistency(outcome: CalibrationOutcome, data: PreparedData) -> dict[str, Any]:
    """``calibration.consistency``: residual RMS and lag-1 autocorrelation per channel (recording order), in units of σ."""
    used = outcome.used
    z = outcome.residuals[used] / outcome.sigma_eff[used]
    n = z.shape[0]
    lag1 = [float(np.sum(z[1:, k] * z[:-1, k]) / max(float(np.sum(z[:, k] ** 2)), 1e-300)) if n > 2 else 0.0 for k in range(6)]
    return {
        "residual_rms": {c: float(np.sqrt(np.mean(outcome.residuals[used, k] ** 2))) for k, c in enumerate(WRENCH_COLUMNS)},
        "residual_lag1_autocorrelation": dict(zip(WRENCH_COLUMNS, lag1)),
        "lag1_z_max": float(max(abs(r) for r in lag1) * np.sqrt(max(n, 1))),
        "configurations_excluded_frozen": [data.config_ids[k] for k in np.flatnonzero(data.excluded)] if data.excluded is not None else [],
    }


def predicted_accuracy(
    robot: Robot, p: Array, free: NDArray[np.intp], covariance: Array, seed: int, pools: tuple[ConfigurationPool, ConfigurationPool] | None = None
) -> dict[str, Array]:
    """Predicted RMS position error (Cramér–Rao, :func:`wrenchcal.validate.predicted_position_rms`) over a 4,000-configuration Ω and over Ω_t, m.

    Parameters
    ----------
    robot : Robot
    p : ndarray, shape (P,)
        Calibrated parameters, SI.
    free : ndarray of int, shape (k,)
        Identified entries of ``(p, bias)``.
    covariance : ndarray, shape (k, k)
        Their covariance, SI.
    seed : int
        Seed of the two pools.
    pools : (ConfigurationPool, ConfigurationPool), optional
        :func:`accuracy_pools` ``(robot, seed)`` when the caller has them.

    Returns
    -------
    dict of str to ndarray
        ``"whole"`` and ``"target"``: the error at each configuration of the pool, m.
    """
    from wrenchcal.validate import predicted_position_rms

    whole, target = accuracy_pools(robot, seed) if pools is None else pools
    kin = free < len(p)
    cov = covariance[np.ix_(kin, kin)]
    return {name: predicted_position_rms(robot, pool.q, p, free[kin], cov) for name, pool in (("whole", whole), ("target", target))}


def accuracy_pools(robot: Robot, seed: int) -> tuple[ConfigurationPool, ConfigurationPool]:
    """The whole and target pools (4,000 configurations of the whole workspace, seed ``seed``) of the predicted accuracy and the verdict."""
    from wrenchcal.cache import make_pools

    return make_pools(robot, 4000, np.random.default_rng(seed))


@dataclass(frozen=True)
class RecordingCalibration:
    """A recording calibrated end to end (:func:`calibrate_recording`): the fit, its data and the parameter file.

    Attributes
    ----------
    outcome : CalibrationOutcome
        The fit (parameters, bias, uncertainty, residuals, flags).
    data : PreparedData
        The recording averaged per configuration, spikes dropped.
    selection : ParameterSelection
        What was fitted, and why the rest kept its start value.
    predicted : dict of str to ndarray
        Predicted RMS position error over Ω (``"whole"``) and Ω_t (``"target"``) per configuration, m.
    document : dict
        The calibrated parameter file (``wrenchcal calibrate --out``), file units (:meth:`as_dict`).
    verdict : Verdict
        Better than the drawing or not, and why (:mod:`wrenchcal.verdict`).
    belief : CalibrationOutcome
        The posterior the verdict judges with: ``outcome`` itself with the prior
        (the default), a second, MAP fit with ``prior=False``.
    """

    outcome: CalibrationOutcome = field(repr=False)
    data: PreparedData = field(repr=False)
    selection: ParameterSelection = field(repr=False)
    predicted: dict[str, Array] = field(repr=False)
    document: dict[str, Any] = field(repr=False)
    verdict: Verdict = field(repr=False)
    belief: CalibrationOutcome = field(repr=False)

    @property
    def p(self) -> Array:
        """Calibrated robot parameters ``(P,)``, SI."""
        return self.outcome.p

    @property
    def bias(self) -> Array:
        """Calibrated sensor bias ``(6,)``, N and N·m."""
        return self.outcome.bias

    @property
    def status(self) -> str:
        """The final fit's status name (:attr:`CalibrationOutcome.status`)."""
        return self.outcome.status

    @property
    def success(self) -> bool:
        """True when the final fit converged."""
        return self.outcome.success

    @property
    def message(self) -> str:
        """One line: the verdict first, then parameters fitted, reduced χ², flags and the predicted position accuracy."""
        cal = self.document["calibration"]
        return (
            f"{self.verdict.verdict}: {self.verdict.reason}. "
            f"{len(self.outcome.identifiable)} parameters identified ({len(self.outcome.free)} fitted{' with the prior' if self.outcome.prior_sigma is not None else ''}), "
            f"reduced chi2 {cal['reduced_chi2']:.3f}, flagged {len(cal['flagged'])} configuration(s)"
            + ("" if self.selection.fit == "payload" else f"; predicted RMS position error {cal['predicted_position_rms_mm']['target']['rms']:.3f} mm (target workspace)")
        )

    def as_dict(self) -> dict[str, Any]:
        """The calibrated parameter file as JSON (``format``, ``robot``, ``parameters``, ``sensor_bias``, ``calibration``, …)."""
        return self.document

    def residual_columns(self, robot: Robot | None = None) -> dict[str, Any]:
        """The per-configuration residual table (``calibrate``'s ``_residuals.csv``): ids, counts, residuals, χ², flags.

        Parameters
        ----------
        robot : Robot, optional
            The calibrated robot: adds ``before_residual_Fx_N … before_residual_Tz_Nm``,
            measured − the start parameters' model (the drawing, or ``--params``) with the
            *calibrated* bias, N and N·m (``calibrate`` writes them).
        """
        data, outcome = self.data, self.outcome
        columns: dict[str, Any] = {"config_id": list(data.config_ids), "samples": data.counts.tolist(), "dropped": data.dropped.tolist()}
        columns |= {f"residual_{c}": outcome.residuals[:, k] for k, c in enumerate(WRENCH_COLUMNS)}
        if robot is not None:
            before = data.wrench - robot.forward(data.q, outcome.start[: len(outcome.p)]).wrench - outcome.bias
            columns |= {f"before_residual_{c}": before[:, k] for k, c in enumerate(WRENCH_COLUMNS)}
        columns |= {"chi2": outcome.standardised, "flagged": outcome.flagged, "used": outcome.used}
        return columns

    def report(self, residuals_name: str, robot: Robot | None = None, figure_paths: dict[str, Path] | None = None, accuracy_name: str | None = None) -> Any:
        """The calibration report (``to_markdown()``, ``to_html()``), linking the residual table ``residuals_name``.

        Parameters
        ----------
        residuals_name : str
            File name of the residual table.
        robot : Robot, optional
            The calibrated robot (the figure's "before" residuals, :meth:`residual_columns`).
        figure_paths : dict of str to Path, optional
            Where to write each figure (``wrenchcal.cli.calibration_side_files``'s ``figure_*``
            entries): the PNGs are written atomically and embedded in the HTML. None: no figures.
        accuracy_name : str, optional
            File name of the predicted-accuracy table (:func:`wrenchcal.report.calibration_report.accuracy_columns`).
        """
        import json

        from wrenchcal.report.calibration_report import accuracy_columns, build_calibration_document

        return build_calibration_document(
            json.loads(json.dumps(self.document)), residuals_name, self.residual_columns(robot), accuracy_columns(self.predicted), figure_paths, accuracy_name
        )


def calibrate_recording(
    robot: Robot,
    recording: Recording,
    p_start: Array | None = None,
    *,
    fit: str = "all",
    keep_outliers: bool = False,
    seed: int = 0,
    data_path: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] | None = None,
    prior: bool = True,
    selection: ParameterSelection | None = None,
) -> RecordingCalibration:
    """Calibrate a robot from a recording: check it, select what it identifies, fit, judge, build the parameter file.

    Parameters
    ----------
    robot : Robot
    recording : Recording
        Wrench samples in configurations (:func:`wrenchcal.recording.read_recording`).
    p_start : ndarray, shape (P,), optional
        Start parameters (the drawing, the prior's centre), SI; default nominal.
    fit : {"all", "payload"}
        Everything the recording can identify, or only the bias, tool mass and
        CoG and the mounting tilt (the kinematics stay at ``p_start``).
    keep_outliers : bool
        Keep flagged configurations in the final fit.
    seed : int
        Seed of the reference pools (the identifiable set, the predicted accuracy, the verdict's target).
    data_path : path, optional
        Where the recording came from: its file name goes into the document
        (``description``, ``calibration.data``).
    log : callable, optional
        ``log(line)`` for one-line notes (samples kept and dropped, plausibility findings).
    prior : bool
        Maximum a posteriori with the robot's tolerances (default); False: the
        plain least-squares fit of the identifiable parameters (``--no-prior``).
    selection : ParameterSelection, optional
        :func:`select_parameters`'s result for this robot, ``fit`` and ``seed``,
        when the caller already has it (a sweep calibrating many recordings).

    Returns
    -------
    RecordingCalibration

    Raises
    ------
    CalibrationFailed
        If the recording does not identify the parameters (rank-deficient) or the fit does not converge.
    InputError
        If the recording does not fit the robot.
    """
    from wrenchcal.io import parameter_document
    from wrenchcal.plausibility import check_lever_before_fit, check_mass_before_fit, check_samples

    say = log if log is not None else (lambda line: None)
    p0 = robot.params.nominal.copy() if p_start is None else np.asarray(p_start, dtype=float)
    n_params = len(robot.params)
    settings = CalibrateSettings(exclude_flagged=not keep_outliers, seed=seed)
    data = prepare(recording, robot, settings)
    say(f"{len(data.config_ids)} configurations, {int(data.counts.sum())} samples kept, {int(data.dropped.sum())} dropped as spikes")
    m_index = robot.params.index["m"]
    findings = check_samples(data.config_ids, data.frozen, data.wrench)
    mass_findings, measured_mass = check_mass_before_fit(data.wrench, float(p0[m_index]))
    findings += mass_findings
    findings += check_lever_before_fit(data.wrench, cog_in_sensor_frame(robot, p0), robot.tolerances.cog_radius)
    for finding in findings:
        say(f"check: {finding.message}")
    silent = next((f for f in findings if f.check == "dead_channel" and len(f.columns.split(", ")) == 6), None)
    if silent is not None:  # no channel moves: there is no weight to fit
        raise CalibrationFailed(f"the recording is inconsistent: {silent.message}")
    if selection is None:
        selection = select_parameters(robot, settings, fit)
    start = p0.copy()
    if measured_mass is not None:
        start[m_index] = measured_mass
    centre = np.concatenate([p0, np.zeros(6)])
    prior_sigma = _prior_sigma(robot, p0)
    fitted = np.arange(n_params + 6, dtype=np.intp) if fit == "all" else np.array(sorted(_payload_candidates(robot)), dtype=np.intp)
    free = selection.free

    def solve(sigma: Array | None) -> CalibrationOutcome:
        """The fit without a prior (``sigma`` None) or with the prior of standard deviations ``sigma`` about the drawing."""
        if sigma is None:
            return calibrate(robot, data, start, settings, free=free)
        return calibrate(robot, data, start, settings, free=free, prior_sigma=sigma, fitted=fitted, prior_centre=centre)

    try:
        outcome = solve(prior_sigma if prior else None)
        belief = outcome if prior else solve(prior_sigma)
    except CalibrationFailed as exc:
        cause = next((f for f in findings if f.severity == "inconsistent"), None)
        if cause is None:
            raise
        raise CalibrationFailed(f"the recording is inconsistent: {cause.message}; the fit then failed: {exc}") from None
    conflicts = prior_conflicts(belief)
    if conflicts:  # the drawing is off by more than its tolerances: fit and predict with them widened to match
        widened = prior_sigma.copy()
        widened[list(conflicts)] *= np.abs(list(conflicts.values()))
        refit: CalibrationOutcome | None
        try:
            refit = solve(widened)
        except CalibrationFailed:
            refit = None
        if refit is not None:
            belief = refit
            outcome = refit if prior else outcome
        findings.append(_conflict_finding(robot.params.file_keys + BIAS_NAMES, conflicts, widened=refit is not None))
        say(f"check: {findings[-1].message}")
    pools = accuracy_pools(robot, seed)
    predicted = predicted_accuracy(robot, outcome.p, outcome.free, outcome.covariance, seed, pools)
    verdict = assess(robot, outcome, belief, fit, pools[1].q, findings)
    for finding in verdict.findings[len(findings):]:
        say(f"check: {finding.message}")
    name = "recording" if data_path is None else Path(data_path).name
    extra = outcome_document(robot, outcome, data, name, predicted, selection, verdict=verdict, belief=belief)
    se = np.where(np.isin(np.arange(n_params), outcome.kinematic_free), outcome.standard_errors[:n_params], np.nan)
    document = parameter_document(robot.params, robot.name, outcome.p, standard_errors=se, description=f"calibrated by wrenchcal from {name}", extra=extra)
    return RecordingCalibration(outcome=outcome, data=data, selection=selection, predicted=predicted, document=document, verdict=verdict, belief=belief)


#: An entry the data do not pin down (posterior σ above :data:`INFORMED_RATIO` of its prior σ) that the
#: fit moved further than this many prior σ from the drawing: the data contradict the tolerances.
PRIOR_CONFLICT_SIGMA = 4.0


def prior_conflicts(belief: CalibrationOutcome) -> dict[int, float]:
    """Entries of ``(p, bias)`` where the data contradict the prior, index → ``(μ_j − drawing_j) / σ_j``.

    An entry counts when the fit moved it more than :data:`PRIOR_CONFLICT_SIGMA`
    prior σ from the drawing although the data do not determine it on their own
    (posterior σ above :data:`INFORMED_RATIO` of the prior σ): the data moved a
    combination gravity sees (the sum of two parallel joints' offsets) by far
    more than the tolerances allow, and the prior split it among entries whose
    individual values gravity cannot see.  Under the prior, ``μ_j − drawing_j`` is
    normal with a variance below ``σ_j²`` (the prior's less the posterior's), so
    such a move has a probability below ``P(|N(0, 1)| > 4) = 6·10⁻⁵`` per entry;
    when it happens, the tolerances understate
    the drawing's errors, in what gravity cannot see as well.
    """
    if belief.prior_sigma is None:
        return {}
    estimate = np.concatenate([belief.p, belief.bias])
    posterior = np.sqrt(np.clip(np.diag(belief.covariance), 0.0, None))
    out = {}
    for k, j in enumerate(belief.free):
        sigma = belief.prior_sigma[j]
        z = (estimate[j] - belief.start[j]) / sigma
        if abs(z) > PRIOR_CONFLICT_SIGMA and posterior[k] > INFORMED_RATIO * sigma:
            out[int(j)] = float(z)
    return out


def _conflict_finding(keys: tuple[str, ...], conflicts: dict[int, float], widened: bool) -> Finding:
    """The note of a prior-data conflict (:func:`prior_conflicts`); ``widened``: the fit with the widened prior converged."""
    names = ", ".join(keys[j] for j in conflicts)
    largest = max(abs(z) for z in conflicts.values())
    then = "the fit and its predictions widen them to match" if widened else "the fit with them widened did not converge: the predictions are optimistic"
    return Finding(
        "prior_conflict", names,
        f"{names}: the data moved a combination gravity sees {largest:.3g}× its tolerance from the drawing: "
        f"the drawing is off by more than its tolerances allow; {then}",
        "note", largest,
    )


def _prior_sigma(robot: Robot, p_start: Array) -> Array:
    """The prior's σ of ``(p, bias)`` (:meth:`wrenchcal.priors.Tolerances.sigma`), the mass's widened to the start mass."""
    sigma = robot.tolerances.sigma(robot.params)
    m_index = robot.params.index["m"]
    sigma[m_index] = max(sigma[m_index], float(p_start[m_index]))
    return sigma


def _full_covariance(outcome: CalibrationOutcome, n_params: int) -> Array:
    """The covariance of every robot parameter ``(P, P)``: the fit's for the fitted entries, the prior's (diagonal) elsewhere."""
    assert outcome.prior_sigma is not None
    cov = np.diag(outcome.prior_sigma[:n_params] ** 2)
    kin = outcome.free < n_params
    index = outcome.free[kin]
    cov[np.ix_(index, index)] = outcome.covariance[np.ix_(kin, kin)]
    return cov


#: Configurations of the target workspace the verdict averages over.
VERDICT_CONFIGURATIONS = 1000


def assess(robot: Robot, outcome: CalibrationOutcome, belief: CalibrationOutcome, fit: str, target_q: Array, findings: list[Finding]) -> Verdict:
    """The verdict of a calibration (:mod:`wrenchcal.verdict`): ``outcome`` judged by the posterior ``belief``.

    Adds the fit's plausibility findings (:func:`wrenchcal.plausibility.check_fit`)
    to ``findings``; the target is the first :data:`VERDICT_CONFIGURATIONS`
    configurations of ``target_q`` (n, n_joints), the robot's target workspace.
    """
    from wrenchcal.plausibility import check_fit
    from wrenchcal.verdict import judge, mean_information, predict_quantity, quantity_jacobians
    n_params = len(robot.params)
    m_index = robot.params.index["m"]
    cog_fit = cog_in_sensor_frame(robot, outcome.p)
    cog_start = cog_in_sensor_frame(robot, outcome.start[:n_params])
    all_findings = list(findings) + check_fit(
        cog_fit, cog_start, float(outcome.p[m_index]), float(outcome.start[m_index]), outcome.residuals, outcome.used, outcome.flagged, robot.tolerances.cog_radius,
        lever_checked=any(f.check == "cog_distance" for f in findings),
    )
    target = target_q[:VERDICT_CONFIGURATIONS]
    mean = belief.p
    cov = _full_covariance(belief, n_params)
    assert belief.prior_sigma is not None
    prior_cov = np.diag(belief.prior_sigma[:n_params] ** 2)
    quantities = [
        predict_quantity(name, unit, factor, mean_information(jac), outcome.start[:n_params], outcome.p, mean, cov, prior_cov)
        for name, unit, factor, jac in quantity_jacobians(robot, target, mean, fit)
    ]
    extra = ""
    position = next((q for q in quantities if q.name == "position"), None)
    if position is not None and position.status != "improves":
        extra = "gravity sees orientation only: translations and heading about gravity keep the drawing's error"
    return judge(quantities, all_findings, extra)

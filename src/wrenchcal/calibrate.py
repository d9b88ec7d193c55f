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
   ``scipy.optimize.least_squares`` with a soft-L1 loss on the residuals weighted
   by ``1/σ``, started there; then each configuration's squared standardised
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
from scipy import special

from wrenchcal.errors import CalibrationFailed, InputError
from wrenchcal.identify import IdentificationResult, IdentifySettings, Prediction, ScipySettings, identify
from wrenchcal.jacobian import robot_identifiability
from wrenchcal.recording import Recording
from wrenchcal.robots.base import WRENCH_COLUMNS, Robot
from wrenchcal.scaling import DEFAULT_RANK_RTOL, column_norms, numerical_rank, singular_values

Array = NDArray[np.float64]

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
        Loss of the robust fit (``scipy.optimize.least_squares``): 'soft_l1',
        'huber', 'cauchy', 'arctan' or 'linear'.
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
    """

    config_ids: tuple[str, ...]
    q: Array
    wrench: Array
    sigma_mean: Array | None
    sigma: Array | None
    counts: NDArray[np.int_]
    dropped: NDArray[np.int_]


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
    residual_sq = np.zeros(6)
    dof = 0
    for k in range(n):
        samples = recording.wrench[recording.sample_config == k]
        keep = samples
        if len(samples) >= settings.min_samples_to_filter:
            median = np.median(samples, axis=0)
            mad = 1.4826 * np.median(np.abs(samples - median), axis=0)
            far = np.abs(samples - median) > settings.sample_outlier_mads * np.where(mad > 0, mad, np.inf)
            kept = samples[~np.any(far, axis=1)]
            if 2 * len(kept) >= len(samples):  # a filter that drops most samples is not finding spikes
                keep = kept
        counts[k], dropped[k] = len(keep), len(samples) - len(keep)
        wrench[k] = keep.mean(axis=0)
        if len(keep) > 1:
            residual_sq += np.sum((keep - wrench[k]) ** 2, axis=0)
            dof += len(keep) - 1
    if dof == 0:
        return PreparedData(recording.config_ids, recording.q, wrench, None, None, counts, dropped)
    sigma = np.sqrt(residual_sq / dof)
    if np.any(sigma <= 0):
        raise InputError("the recorded wrench does not vary within any configuration on some axis: cannot estimate the sensor noise")
    return PreparedData(recording.config_ids, recording.q, wrench, sigma / np.sqrt(counts)[:, None], sigma, counts, dropped)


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

    Raises
    ------
    ValueError
        For an unknown ``fit``.
    """
    from wrenchcal.explain import explain_eliminated
    from wrenchcal.workspace import make_pools

    if fit not in FIT_CHOICES:
        raise ValueError(f"fit must be one of {', '.join(FIT_CHOICES)}, got {fit!r}")
    whole, _ = make_pools(robot, settings.reference_pool, np.random.default_rng(settings.seed))
    jac = augmented_predictor(robot, whole.q)(np.concatenate([robot.params.nominal, np.zeros(6)])).jacobian
    names = robot.params.names + BIAS_NAMES
    columns = list(range(len(names))) if fit == "all" else _payload_candidates(robot)
    kept_names = tuple(names[c] for c in columns)
    ident = robot_identifiability(robot, jac[:, columns], kept_names)
    free = np.array(sorted(columns[k] for k in ident.identifiable), dtype=np.intp)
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
) -> CalibrationOutcome:
    """Identify ``(p, bias)`` from prepared data (see the module docstring).

    ``free`` (indices into ``(p, bias)``) skips :func:`identifiable_set` when the
    caller already has it.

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
    n = data.q.shape[0]
    if n * 6 <= len(free):
        # too few configurations is a rank deficiency like any other: exit status 3, as for 6–12 poses that do not identify
        raise CalibrationFailed(f"rank-deficient: {n} configurations cannot identify {len(free)} parameters (kinematics, bias, mass, centre of gravity): record at least {len(free) // 6 + 1}, better {len(free)}")
    start = np.concatenate([robot.params.nominal if p_start is None else p_start, np.zeros(6)])
    predict = augmented_predictor(robot, data.q)
    check = predict(start)
    if not check.valid:
        closed = robot.forward(data.q, start[:n_params]).assembled
        bad = [data.config_ids[k] for k in np.flatnonzero(~closed)]
        raise InputError(f"the start parameters cannot assemble {len(bad)} configuration(s): {', '.join(bad[:5])}")
    _check_rank(check.jacobian[:, free], f"these {n} configurations do not identify the {len(free)} parameters")
    measured = data.wrench.reshape(-1)
    if data.sigma_mean is not None:
        sigma_mean = data.sigma_mean
    else:
        first = identify(predict, measured, start, free)
        if not first.success:
            raise CalibrationFailed(f"did not converge: {first.message}")
        # one sample per configuration: noise from the residuals, robustly (scaled MAD)
        mad = 1.4826 * np.median(np.abs(first.residuals.reshape(n, 6)), axis=0) * np.sqrt(6 * n / (6 * n - len(free)))
        sigma_mean = np.broadcast_to(np.maximum(mad, np.finfo(float).tiny), (n, 6)).copy()
    plain = identify(predict, measured, start, free, weights=1.0 / sigma_mean.reshape(-1))
    if not plain.success:
        raise CalibrationFailed(f"did not converge: {plain.message}")
    robust_settings = IdentifySettings(method="scipy", scipy=ScipySettings(loss=settings.robust_loss, f_scale=settings.robust_scale))  # type: ignore[arg-type]  # robust_loss is a str: ScipySettings checks it against the losses
    robust = identify(predict, measured, plain.p, free, weights=1.0 / sigma_mean.reshape(-1), settings=robust_settings)
    if not robust.success:
        raise CalibrationFailed(f"robust fit did not converge: {robust.message}")
    # errors that repeat within a configuration but not across them (deflection,
    # hysteresis, temperature) are not in the within-configuration noise: inflate
    # σ per group (forces, torques) by the median standardised residual of the
    # robust fit, never below 1, and fit again
    residual = robust.residuals.reshape(n, 6) / sigma_mean
    half = _chi2_quantile(0.5, 3)
    inflation = np.array([max(1.0, float(np.sqrt(np.median(np.sum(residual[:, g] ** 2, axis=1)) / half))) for g in (slice(0, 3), slice(3, 6))])
    sigma_eff = sigma_mean * np.repeat(inflation, 3)
    if np.any(inflation > 1.0):
        robust = identify(predict, measured, robust.p, free, weights=1.0 / sigma_eff.reshape(-1), settings=robust_settings)
        if not robust.success:
            raise CalibrationFailed(f"robust fit did not converge: {robust.message}")
    standardised = np.sum((robust.residuals.reshape(n, 6) / sigma_eff) ** 2, axis=1)
    flagged = standardised > _chi2_quantile(settings.outlier_quantile, 6)
    used = ~flagged if settings.exclude_flagged else np.ones(n, dtype=bool)
    flagged_ids = ", ".join(data.config_ids[k] for k in np.flatnonzero(flagged)[:8])
    if used.sum() * 6 <= len(free):
        raise CalibrationFailed(f"{int(flagged.sum())} of {n} configurations flagged as outliers ({flagged_ids}): too few left to calibrate")
    final_predict = augmented_predictor(robot, data.q[used])
    _check_rank(
        final_predict(robust.p).jacobian[:, free],
        f"without the {int(flagged.sum())} flagged configuration(s) ({flagged_ids}) the other {int(used.sum())} do not identify the {len(free)} parameters "
        "(--keep-outliers keeps them)",
    )
    final = identify(final_predict, data.wrench[used].reshape(-1), robust.p, free, weights=1.0 / sigma_eff[used].reshape(-1), settings=IdentifySettings(covariance="estimated"))
    if not final.success:
        raise CalibrationFailed(f"final fit did not converge: {final.message}")
    residuals = data.wrench - (predict(final.p).values.reshape(n, 6))
    standardised = np.sum((residuals / sigma_eff) ** 2, axis=1)
    dof = int(used.sum()) * 6 - len(free)
    t = float(special.stdtrit(dof, 0.975))
    se = final.standard_errors
    interval = np.column_stack([final.p - t * se, final.p + t * se])
    cov = final.covariance
    sd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd, sd)
    pairs = [(names[free[a]], names[free[b]], float(corr[a, b])) for a in range(len(free)) for b in range(a + 1, len(free))]
    pairs.sort(key=lambda item: -abs(item[2]))
    noise = data.sigma if data.sigma is not None else sigma_mean[0]
    return CalibrationOutcome(
        p=final.p[:n_params], bias=final.p[n_params:], names=names, free=free, standard_errors=se, interval_95=interval,
        correlations=pairs[:10], covariance=cov, residuals=residuals, standardised=standardised, flagged=flagged, used=used,
        result=final, noise_sigma=np.asarray(noise, dtype=float), inflation=inflation,
    )


def _chi2_quantile(probability: float, dof: int) -> float:
    """Quantile of the χ² distribution (``scipy.stats.chi2.ppf``, without importing scipy.stats: ~1 s)."""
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
    robot: Robot, outcome: CalibrationOutcome, data: PreparedData, data_name: str, predicted: dict[str, Array], selection: ParameterSelection | None = None
) -> dict:
    """The calibrated parameter file's optional entries (file units) for ``io.write_parameters``.

    ``predicted`` maps pool names to the predicted RMS position error per
    configuration (m); ``selection`` adds ``calibration.fit`` and
    ``calibration.not_identified`` (file key → why it kept its start value).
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
    lever = np.array([x[names.index(a)] - x[names.index(b)] for a, b in (("xG", "xS"), ("yG", "yS"), ("zG", "zS"))])
    from wrenchcal.rotations import euler_xyz

    rs = euler_xyz(*(x[names.index(k)] for k in ("alphaS", "betaS", "gammaS")))
    m_index = names.index("m")
    result = outcome.result
    dof = max(int(outcome.used.sum()) * 6 - len(free), 1)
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
            "reduced_chi2": float(result.cost / dof),
            "identified": [keys[j] for j in sorted(free)],
            "strongest_correlations": [[a if a in BIAS_NAMES else spec.file_keys[spec.index[a]], b if b in BIAS_NAMES else spec.file_keys[spec.index[b]], r] for a, b, r in outcome.correlations],
            "tool": {
                "mass_kg": float(x[m_index]),
                "mass_standard_error_kg": float(outcome.standard_errors[m_index]),
                "cog_sensor_frame_mm": [float(v) for v in (rs.T @ lever) * 1e3],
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
        },
    }


def predicted_accuracy(robot: Robot, p: Array, free: NDArray[np.intp], covariance: Array, seed: int) -> dict[str, Array]:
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

    Returns
    -------
    dict of str to ndarray
        ``"whole"`` and ``"target"``: the error at each configuration of the pool, m.
    """
    from wrenchcal.workspace import make_pools
    from wrenchcal.validate import predicted_position_rms

    whole, target = make_pools(robot, 4000, np.random.default_rng(seed))
    kin = free < len(p)
    cov = covariance[np.ix_(kin, kin)]
    return {name: predicted_position_rms(robot, pool.q, p, free[kin], cov) for name, pool in (("whole", whole), ("target", target))}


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
    """

    outcome: CalibrationOutcome = field(repr=False)
    data: PreparedData = field(repr=False)
    selection: ParameterSelection = field(repr=False)
    predicted: dict[str, Array] = field(repr=False)
    document: dict[str, Any] = field(repr=False)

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
        """One line: parameters fitted, reduced χ², flags and the predicted position accuracy."""
        cal = self.document["calibration"]
        return (
            f"{len(self.outcome.free)} parameters, reduced chi2 {cal['reduced_chi2']:.3f}, flagged {len(cal['flagged'])} configuration(s); "
            f"predicted RMS position error {cal['predicted_position_rms_mm']['target']['rms']:.3f} mm (target workspace)"
        )

    def as_dict(self) -> dict[str, Any]:
        """The calibrated parameter file as JSON (``format``, ``robot``, ``parameters``, ``sensor_bias``, ``calibration``, …)."""
        return self.document

    def residual_columns(self) -> dict[str, Any]:
        """The per-configuration residual table (``calibrate``'s ``_residuals.csv``): ids, counts, residuals, χ², flags."""
        data, outcome = self.data, self.outcome
        columns: dict[str, Any] = {"config_id": list(data.config_ids), "samples": data.counts.tolist(), "dropped": data.dropped.tolist()}
        columns |= {f"residual_{c}": outcome.residuals[:, k] for k, c in enumerate(WRENCH_COLUMNS)}
        columns |= {"chi2": outcome.standardised, "flagged": outcome.flagged, "used": outcome.used}
        return columns

    def report(self, residuals_name: str) -> Any:
        """The calibration report (``to_markdown()``, ``to_html()``), linking the residual table ``residuals_name``."""
        import json

        from wrenchcal.report.calibration_report import build_calibration_document

        return build_calibration_document(json.loads(json.dumps(self.document)), residuals_name)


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
) -> RecordingCalibration:
    """Calibrate a robot from a recording: select what it identifies, fit, predict the accuracy, build the parameter file.

    Parameters
    ----------
    robot : Robot
    recording : Recording
        Wrench samples in configurations (:func:`wrenchcal.recording.read_recording`).
    p_start : ndarray, shape (P,), optional
        Start parameters, SI; default nominal.
    fit : {"all", "payload"}
        Everything the recording can identify, or only the bias, tool mass and
        CoG and the mounting tilt (the kinematics stay at ``p_start``).
    keep_outliers : bool
        Keep flagged configurations in the final fit.
    seed : int
        Seed of the reference pools (the identifiable set, the predicted accuracy).
    data_path : path, optional
        Where the recording came from: its file name goes into the document
        (``description``, ``calibration.data``).
    log : callable, optional
        ``log(line)`` for one-line notes (samples kept and dropped).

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

    p0 = robot.params.nominal.copy() if p_start is None else np.asarray(p_start, dtype=float)
    settings = CalibrateSettings(exclude_flagged=not keep_outliers, seed=seed)
    data = prepare(recording, robot, settings)
    if log is not None:
        log(f"{len(data.config_ids)} configurations, {int(data.counts.sum())} samples kept, {int(data.dropped.sum())} dropped as spikes")
    selection = select_parameters(robot, settings, fit)
    outcome = calibrate(robot, data, p0, settings, free=selection.free)
    predicted = predicted_accuracy(robot, outcome.p, outcome.free, outcome.covariance, seed)
    name = "recording" if data_path is None else Path(data_path).name
    extra = outcome_document(robot, outcome, data, name, predicted, selection)
    se = np.where(np.isin(np.arange(len(robot.params)), outcome.kinematic_free), outcome.standard_errors[: len(robot.params)], np.nan)
    document = parameter_document(robot.params, robot.name, outcome.p, standard_errors=se, description=f"calibrated by wrenchcal from {name}", extra=extra)
    return RecordingCalibration(outcome=outcome, data=data, selection=selection, predicted=predicted, document=document)

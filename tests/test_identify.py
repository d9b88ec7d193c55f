"""Tests of wrenchcal.identify on small toy models built here.

Models
------
* ``planar``: a planar 2-link arm carrying an accelerometer on link 1 and a
  force-torque sensor on link 2; both see gravity only. Parameters (P = 7):
  ``off1, off2`` joint offsets (rad), ``k2`` joint-2 gain error (-), ``m`` tool
  mass (kg), ``cx, cy`` centre of mass in the sensor frame (m) and ``L`` a link
  length (m) the gravity readings cannot see (a zero Jacobian column, as the
  design notes predict for lengths of a serial arm).
* ``circle``: ``y_i = sqrt(r² − (x_i − c)²)``, valid only where every sqrt
  argument is positive (a stand-in for a mechanism that must close).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from wrenchcal.identify import (
    IdentificationResult,
    IdentifySettings,
    IdentifyStatus,
    Prediction,
    ScipySettings,
    StepControlSettings,
    TerminationSettings,
    identify,
)

G = 9.81  # m/s²
P_TRUE = np.array([0.02, -0.015, 0.01, 0.4, 0.03, -0.05, 0.3])
P_NOMINAL = np.array([0.0, 0.0, 0.0, 0.36, 0.025, -0.04, 0.3])
FREE = np.arange(6)  # L (index 6) is not identifiable
# noise per configuration, [a_x, a_y] m/s², [f_x, f_y] N, tau N·m
SIGMA_HETERO = np.array([0.02, 0.02, 0.2, 0.2, 0.002])


def planar(q: np.ndarray):
    """Return ``predict(p)`` of the planar arm for joint angles ``q`` (N, 2), rad."""
    q1, q2 = q[:, 0], q[:, 1]
    n = q.shape[0]

    def predict(p: np.ndarray) -> Prediction:
        off1, off2, k2, m, cx, cy, _ = p
        phi1 = q1 + off1
        phi2 = phi1 + (1.0 + k2) * q2 + off2
        s1, c1, s2, c2 = np.sin(phi1), np.cos(phi1), np.sin(phi2), np.cos(phi2)
        lever = cx * c2 - cy * s2
        values = np.stack([-G * s1, -G * c1, -m * G * s2, -m * G * c2, -m * G * lever], axis=1)
        jac = np.zeros((n, 5, 7))
        jac[:, 0, 0] = -G * c1
        jac[:, 1, 0] = G * s1
        dphi2_dp = np.stack([np.ones(n), np.ones(n), q2], axis=1)  # off1, off2, k2
        dvalues_dphi2 = np.stack([-m * G * c2, m * G * s2, m * G * (cx * s2 + cy * c2)], axis=1)
        jac[:, 2:, 0:3] = dvalues_dphi2[:, :, None] * dphi2_dp[:, None, :]
        jac[:, 2, 3] = -G * s2
        jac[:, 3, 3] = -G * c2
        jac[:, 4, 3] = -G * lever
        jac[:, 4, 4] = -m * G * c2
        jac[:, 4, 5] = m * G * s2
        return Prediction(values.reshape(-1), jac.reshape(-1, 7), True)

    return predict


def circle(x: np.ndarray):
    """Return ``predict((c, r))`` of the upper half circle sampled at ``x`` (N,)."""

    def predict(p: np.ndarray) -> Prediction:
        c, r = p
        h = r**2 - (x - c) ** 2
        if np.any(h <= 0.0):
            return Prediction(np.full(x.shape, np.nan), np.full((x.size, 2), np.nan), False)
        y = np.sqrt(h)
        return Prediction(y, np.stack([(x - c) / y, r / y], axis=1), True)

    return predict


def joint_samples(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-np.pi, np.pi, size=(n, 2))


@pytest.fixture(scope="module")
def arm():
    q = joint_samples(np.random.default_rng(20240101), 30)
    predict = planar(q)
    return predict, predict(P_TRUE).values


CIRCLE_X = np.linspace(-0.9, 0.9, 15)
CIRCLE_TRUE = np.array([0.0, 0.92])
CIRCLE_START = np.array([0.0, 1.5])


def test_toy_jacobian_matches_central_differences(arm):
    predict, _ = arm
    h = 1e-6
    numeric = np.stack(
        [(predict(P_NOMINAL + h * e).values - predict(P_NOMINAL - h * e).values) / (2 * h)
         for e in np.eye(7)],
        axis=1,
    )
    np.testing.assert_allclose(predict(P_NOMINAL).jacobian, numeric, atol=1e-7)


# --------------------------------------------------------------------------- #
# Noise-free recovery
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("free", [FREE, np.arange(7) < 6, list(FREE[::-1])])
def test_noise_free_recovery_from_nominal(arm, free):
    predict, measured = arm
    result = identify(predict, measured, P_NOMINAL, free)
    assert isinstance(result, IdentificationResult)
    assert result.success and result.status == IdentifyStatus.CONVERGED_STEP, result.message
    np.testing.assert_allclose(result.p, P_TRUE, rtol=1e-9, atol=0)
    assert result.p[6] == P_NOMINAL[6]  # fixed entry untouched
    np.testing.assert_array_equal(result.free, FREE)
    assert result.standard_errors[6] == 0.0
    assert result.cost_history.shape == (result.iterations + 1,)
    assert result.step_rmse_history.shape == (result.iterations,)
    assert np.all(np.diff(result.cost_history) <= 0)
    assert result.residual_rms < 1e-12
    assert result.residuals.shape == measured.shape
    assert np.isfinite(result.condition_number) and result.condition_number >= 1.0


def test_first_iteration_is_paper_eqs_26_to_28(arm):
    """One iteration equals Δ = D⁻¹ (J_scalᵀ J_scal)⁻¹ J_scalᵀ r, p = p_nom + Δ."""
    predict, measured = arm
    settings = IdentifySettings(termination=TerminationSettings(max_iterations=1))
    result = identify(predict, measured, P_NOMINAL, FREE, settings=settings)
    nominal = predict(P_NOMINAL)
    jac = nominal.jacobian[:, FREE]
    scales = np.sqrt(np.sum(jac**2, axis=0))  # Eq. 27
    j_scal = jac / scales
    residual = measured - nominal.values
    delta_scal = np.linalg.solve(j_scal.T @ j_scal, j_scal.T @ residual)  # Eq. 26
    expected = P_NOMINAL.copy()
    expected[FREE] += delta_scal / scales  # Eqs. 27-28
    np.testing.assert_allclose(result.p, expected, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(
        result.step_rmse_history, [np.sqrt(np.mean(delta_scal**2))], rtol=1e-10
    )


def test_iterates_and_stopping_are_independent_of_parameter_units(arm):
    """Column scaling (Eq. 27) makes the scaled-step RMSE unit-free: same run in mm."""
    predict, measured = arm
    to_mm = np.array([1.0, 1.0, 1.0, 1.0, 1e3, 1e3, 1e3])

    def predict_mm(p_mm: np.ndarray) -> Prediction:
        inner = predict(p_mm / to_mm)
        return Prediction(inner.values, inner.jacobian / to_mm, inner.valid)

    metres = identify(predict, measured, P_NOMINAL, FREE)
    millimetres = identify(predict_mm, measured, P_NOMINAL * to_mm, FREE)
    assert metres.iterations == millimetres.iterations
    np.testing.assert_allclose(
        millimetres.step_rmse_history, metres.step_rmse_history, rtol=1e-6, atol=1e-13
    )
    np.testing.assert_allclose(millimetres.p / to_mm, metres.p, rtol=1e-12)
    np.testing.assert_allclose(millimetres.condition_number, metres.condition_number, rtol=1e-9)


@pytest.mark.parametrize("offset_error", [1.0, 3.0])
def test_far_start_converges(arm, offset_error):
    predict, measured = arm
    start = P_NOMINAL.copy()
    start[0] += offset_error
    start[1] -= offset_error
    result = identify(predict, measured, start, FREE)
    assert result.success, result.message
    wrapped = np.angle(np.exp(1j * (result.p[:2] - P_TRUE[:2])))  # offsets mod 2π
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-12)
    np.testing.assert_allclose(result.p[2:], P_TRUE[2:], rtol=1e-9)


# --------------------------------------------------------------------------- #
# Step control on a model with a validity region
# --------------------------------------------------------------------------- #


def test_full_step_leaves_validity_region_and_step_control_recovers():
    predict = circle(CIRCLE_X)
    measured = predict(CIRCLE_TRUE).values
    start = predict(CIRCLE_START)
    full_step = np.linalg.lstsq(start.jacobian, measured - start.values, rcond=None)[0]
    assert not predict(CIRCLE_START + full_step).valid  # the plain iteration would fail

    result = identify(predict, measured, CIRCLE_START, [0, 1])
    assert result.success, result.message
    np.testing.assert_allclose(result.p, CIRCLE_TRUE, rtol=1e-9, atol=1e-12)
    assert result.rejected_trials >= 1
    assert result.shortened_steps >= 1
    assert result.damped_steps == 0
    assert np.all(np.diff(result.cost_history) <= 0)


def test_damping_fallback_when_no_halving_allowed():
    predict = circle(CIRCLE_X)
    measured = predict(CIRCLE_TRUE).values
    settings = IdentifySettings(step_control=StepControlSettings(max_halvings=0))
    result = identify(predict, measured, CIRCLE_START, [0, 1], settings=settings)
    assert result.success, result.message
    np.testing.assert_allclose(result.p, CIRCLE_TRUE, rtol=1e-9, atol=1e-12)
    assert result.damped_steps >= 1
    assert result.shortened_steps >= result.damped_steps


@pytest.mark.parametrize("method", ["gauss-newton", "scipy"])
def test_invalid_start_is_reported(method):
    predict = circle(CIRCLE_X)
    measured = predict(CIRCLE_TRUE).values
    start = np.array([0.0, 0.5])  # r < max|x - c|: cannot be evaluated
    result = identify(predict, measured, start, [0, 1], settings=IdentifySettings(method=method))
    assert result.status == IdentifyStatus.INVALID_MODEL
    assert not result.success
    assert "invalid at p_start" in result.message
    assert result.iterations == 0
    np.testing.assert_array_equal(result.p, start)
    assert np.isnan(result.cost) and np.all(np.isnan(result.covariance))
    assert result.cost_history.size == 0


def test_max_iterations_is_reported(arm):
    predict, measured = arm
    settings = IdentifySettings(termination=TerminationSettings(max_iterations=2))
    result = identify(predict, measured, P_NOMINAL, FREE, settings=settings)
    assert result.status == IdentifyStatus.MAX_ITERATIONS
    assert not result.success
    assert result.iterations == 2
    assert "max_iterations=2" in result.message
    assert result.cost_history.shape == (3,) and result.step_rmse_history.shape == (2,)


def test_scipy_max_nfev_is_reported(arm):
    predict, measured = arm
    settings = IdentifySettings(method="scipy", scipy=ScipySettings(max_nfev=1))
    result = identify(predict, measured, P_NOMINAL, FREE, settings=settings)
    assert result.status == IdentifyStatus.MAX_ITERATIONS
    assert not result.success


@pytest.mark.parametrize("method", ["gauss-newton", "scipy"])
def test_unidentifiable_parameter_is_singular(arm, method):
    predict, measured = arm
    settings = IdentifySettings(method=method)
    result = identify(predict, measured, P_NOMINAL, np.arange(7), settings=settings)
    assert result.status == IdentifyStatus.SINGULAR
    assert not result.success
    assert "[6]" in result.message
    assert np.all(np.isnan(result.covariance))


def test_rank_deficient_free_set_is_singular():
    """Two offsets that only enter as a sum: collinear, not zero, columns."""
    q = joint_samples(np.random.default_rng(3), 10)
    inner = planar(q)

    def only_link2(p: np.ndarray) -> Prediction:  # drop the accelerometer rows
        full = inner(p)
        keep = np.tile([False, False, True, True, True], q.shape[0])
        return Prediction(full.values[keep], full.jacobian[keep], True)

    measured = only_link2(P_TRUE).values
    result = identify(only_link2, measured, P_NOMINAL, [0, 1, 3])
    assert result.status == IdentifyStatus.SINGULAR
    assert "reciprocal condition number" in result.message


def test_wrong_jacobian_gives_no_progress(arm):
    predict, measured = arm

    def uphill(p: np.ndarray) -> Prediction:
        inner = predict(p)
        return Prediction(inner.values, -inner.jacobian, True)

    result = identify(uphill, measured, P_NOMINAL, FREE)
    assert result.status == IdentifyStatus.NO_PROGRESS
    assert not result.success
    assert result.iterations == 0
    settings = IdentifySettings().step_control
    assert result.rejected_trials == 1 + settings.max_halvings + settings.max_damping_trials


# --------------------------------------------------------------------------- #
# Noise: the estimator agrees with its own covariance
# --------------------------------------------------------------------------- #

N_DRAWS = 200
SIGNIFICANCE = 0.01  # two-sided, for every statistical test below


def _noisy_runs(arm, sigma, weights, covariance, seed):
    predict, measured = arm
    rng = np.random.default_rng(seed)
    sigma_m = np.tile(sigma, measured.size // sigma.size)
    settings = IdentifySettings(covariance=covariance)
    runs = []
    for _ in range(N_DRAWS):
        noisy = measured + sigma_m * rng.standard_normal(measured.size)
        w = None if weights is None else np.tile(weights, measured.size // weights.size)
        result = identify(predict, noisy, P_NOMINAL, FREE, weights=w, settings=settings)
        assert result.success, result.message
        runs.append(result)
    return runs


def _mahalanobis2(result: IdentificationResult) -> float:
    error = (result.p - P_TRUE)[FREE]
    return float(error @ np.linalg.solve(result.covariance, error))


def test_known_sigma_covariance_is_consistent(arm):
    """Σ d² over draws ~ χ²(draws·k) when weights are the true 1/σ."""
    runs = _noisy_runs(arm, SIGMA_HETERO, 1.0 / SIGMA_HETERO, "known", seed=11)
    d2 = np.array([_mahalanobis2(r) for r in runs])
    dof = N_DRAWS * FREE.size
    cdf = scipy.stats.chi2.cdf(d2.sum(), dof)
    assert SIGNIFICANCE / 2 < cdf < 1 - SIGNIFICANCE / 2, (d2.mean(), FREE.size)
    assert all(r.sigma2 == 1.0 for r in runs)


def test_estimated_sigma_covariance_is_consistent(arm):
    """Homoscedastic noise, weights None: d²/k ~ F(k, M − k) (Hotelling)."""
    sigma = np.full(5, 0.02)
    runs = _noisy_runs(arm, sigma, None, "estimated", seed=12)
    m = runs[0].residuals.size
    k = FREE.size
    d2_over_k = np.array([_mahalanobis2(r) for r in runs]) / k
    assert scipy.stats.kstest(d2_over_k, "f", args=(k, m - k)).pvalue > SIGNIFICANCE
    sigma2 = np.array([r.sigma2 for r in runs])
    # (M − k) σ̂²/σ² ~ χ²(M − k), summed over draws
    cdf = scipy.stats.chi2.cdf(np.sum((m - k) * sigma2 / 0.02**2), N_DRAWS * (m - k))
    assert SIGNIFICANCE / 2 < cdf < 1 - SIGNIFICANCE / 2


@pytest.mark.slow
def test_weighted_beats_unweighted_on_heteroscedastic_noise(arm):
    weighted = _noisy_runs(arm, SIGMA_HETERO, 1.0 / SIGMA_HETERO, "known", seed=13)
    unweighted = _noisy_runs(arm, SIGMA_HETERO, None, "estimated", seed=13)
    scale = weighted[0].standard_errors[FREE]  # GLS standard errors (≈ constant)
    mse_w = np.mean([((r.p - P_TRUE)[FREE] / scale) ** 2 for r in weighted], axis=0)
    mse_u = np.mean([((r.p - P_TRUE)[FREE] / scale) ** 2 for r in unweighted], axis=0)
    assert mse_w.sum() < 0.5 * mse_u.sum()


def test_constant_weights_change_only_the_known_covariance(arm):
    predict, measured = arm
    noisy = measured + 0.01 * np.random.default_rng(5).standard_normal(measured.size)
    plain = identify(predict, noisy, P_NOMINAL, FREE)
    c = 7.0
    weights = np.full(measured.size, c)
    scaled = identify(predict, noisy, P_NOMINAL, FREE, weights=weights)
    known = identify(
        predict, noisy, P_NOMINAL, FREE, weights=weights,
        settings=IdentifySettings(covariance="known"),
    )
    # both stop at a cost change of 1e-12 relative: the estimates agree to a
    # small fraction of their standard errors, not to the last bit
    assert np.all(np.abs(scaled.p - plain.p)[FREE] <= 1e-4 * plain.standard_errors[FREE])
    fixed = np.setdiff1d(np.arange(P_NOMINAL.size), FREE)
    np.testing.assert_array_equal(scaled.p[fixed], plain.p[fixed])
    cov_atol = 1e-10 * np.max(np.abs(plain.covariance))
    np.testing.assert_allclose(scaled.covariance, plain.covariance, rtol=1e-8, atol=cov_atol)
    np.testing.assert_allclose(scaled.weighted_residual_rms, c * plain.residual_rms, rtol=1e-10)
    np.testing.assert_allclose(scaled.residual_rms, plain.residual_rms, rtol=1e-10)
    unit_known = plain.covariance / plain.sigma2
    np.testing.assert_allclose(
        known.covariance, unit_known / c**2, rtol=1e-8, atol=cov_atol / plain.sigma2 / c**2
    )


# --------------------------------------------------------------------------- #
# scipy path
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("solver", ["trf", "lm"])
def test_scipy_agrees_with_gauss_newton_noise_free(arm, solver):
    predict, measured = arm
    gauss_newton = identify(predict, measured, P_NOMINAL, FREE)
    settings = IdentifySettings(method="scipy", scipy=ScipySettings(method=solver))
    via_scipy = identify(predict, measured, P_NOMINAL, FREE, settings=settings)
    assert via_scipy.success, via_scipy.message
    assert via_scipy.method == "scipy"
    np.testing.assert_allclose(via_scipy.p, gauss_newton.p, rtol=1e-9)
    np.testing.assert_allclose(via_scipy.p, P_TRUE, rtol=1e-9)


def test_scipy_agrees_with_gauss_newton_on_noisy_data(arm):
    predict, measured = arm
    noisy = measured + 0.02 * np.random.default_rng(8).standard_normal(measured.size)
    gauss_newton = identify(predict, noisy, P_NOMINAL, FREE)
    via_scipy = identify(predict, noisy, P_NOMINAL, FREE, settings=IdentifySettings(method="scipy"))
    np.testing.assert_allclose(
        (via_scipy.p - gauss_newton.p)[FREE] / gauss_newton.standard_errors[FREE], 0.0, atol=1e-5
    )
    np.testing.assert_allclose(
        via_scipy.covariance, gauss_newton.covariance,
        rtol=1e-5, atol=1e-10 * np.max(np.abs(gauss_newton.covariance)),
    )


@pytest.mark.parametrize("solver", ["trf", "lm"])
def test_scipy_handles_the_validity_region(solver):
    predict = circle(CIRCLE_X)
    measured = predict(CIRCLE_TRUE).values
    settings = IdentifySettings(method="scipy", scipy=ScipySettings(method=solver))
    result = identify(predict, measured, CIRCLE_START, [0, 1], settings=settings)
    assert result.success, result.message
    np.testing.assert_allclose(result.p, CIRCLE_TRUE, rtol=1e-9, atol=1e-12)
    assert result.rejected_trials >= 1  # it did visit the invalid region


def test_scipy_robust_loss_resists_outliers(arm):
    predict, measured = arm
    rng = np.random.default_rng(21)
    noisy = measured + 0.01 * rng.standard_normal(measured.size)
    noisy[rng.choice(measured.size, 5, replace=False)] += 3.0  # gross outliers
    linear = identify(predict, noisy, P_NOMINAL, FREE)
    robust = identify(
        predict, noisy, P_NOMINAL, FREE,
        settings=IdentifySettings(
            method="scipy", scipy=ScipySettings(loss="soft_l1", f_scale=0.03)
        ),
    )
    assert robust.success, robust.message
    err_linear = np.abs(linear.p - P_TRUE)[FREE]
    err_robust = np.abs(robust.p - P_TRUE)[FREE]
    assert np.sum(err_robust) < 0.2 * np.sum(err_linear)


@pytest.mark.parametrize("loss", ["soft_l1", "huber", "cauchy", "arctan"])
def test_robust_gauss_newton_finds_scipys_robust_solution(arm, loss):
    """Iteratively reweighted Gauss–Newton minimises scipy's robust objective: the same solution, weighted or not."""
    predict, measured = arm
    rng = np.random.default_rng(22)
    noisy = measured + 0.01 * rng.standard_normal(measured.size)
    noisy[rng.choice(measured.size, 5, replace=False)] += 3.0
    weights = 1.0 / np.tile(SIGMA_HETERO, measured.size // SIGMA_HETERO.size)
    for w, f_scale in ((None, 0.03), (weights, 3.0)):
        start = identify(predict, noisy, P_NOMINAL, FREE, weights=w).p  # both from the least-squares fit, as calibrate starts them
        ours = identify(predict, noisy, start, FREE, weights=w, settings=IdentifySettings(loss=loss, f_scale=f_scale))
        reference = identify(predict, noisy, start, FREE, weights=w, settings=IdentifySettings(method="scipy", scipy=ScipySettings(loss=loss, f_scale=f_scale)))
        assert ours.success and reference.success, (ours.message, reference.message)
        assert ours.method == "gauss-newton"
        # the same minimum, to a millionth of a standard error (both stop at their own tolerances)
        np.testing.assert_allclose((ours.p - reference.p)[FREE] / ours.standard_errors[FREE], 0.0, atol=1e-6)
        np.testing.assert_array_equal(ours.p[6], start[6])  # fixed entries untouched
        assert np.all(np.diff(ours.cost_history) <= 0.0)  # the robust objective never rises
        z = ((1.0 if w is None else w) * ours.residuals / f_scale) ** 2
        rho = {"soft_l1": 2.0 * (np.sqrt(1.0 + z) - 1.0), "huber": np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0), "cauchy": np.log1p(z), "arctan": np.arctan(z)}[loss]
        assert ours.cost_history[-1] == pytest.approx(f_scale**2 * rho.sum(), rel=1e-12)
        assert ours.cost == pytest.approx(np.sum(((1.0 if w is None else w) * ours.residuals) ** 2), rel=1e-12)  # cost stays the plain C
    err_robust = np.abs(ours.p - P_TRUE)[FREE]
    err_linear = np.abs(start - P_TRUE)[FREE]
    if loss == "soft_l1":
        assert np.sum(err_robust) < 0.2 * np.sum(err_linear)


@pytest.mark.parametrize("loss", ["soft_l1", "huber", "cauchy", "arctan"])
def test_loss_derivatives_match_central_differences(loss):
    from wrenchcal.identify import LOSSES

    function = LOSSES[loss]
    assert function is not None
    z = np.array([1e-3, 0.3, 0.9, 1.7, 4.0, 25.0, 1e3])  # both sides of huber's bend at 1
    h = 1e-6 * np.maximum(z, 1.0)
    rho, slope, curvature = function(z)
    plus, minus = function(z + h), function(z - h)
    np.testing.assert_allclose(slope, (plus[0] - minus[0]) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(curvature, (plus[1] - minus[1]) / (2 * h), rtol=1e-5, atol=1e-12)
    assert function(np.zeros(1))[0][0] == 0.0 and function(np.zeros(1))[1][0] == 1.0  # ρ(0) = 0, ρ'(0) = 1: least squares near zero


def test_linear_loss_is_least_squares(arm):
    """loss='linear' is the plain Gauss–Newton, bit for bit (the default)."""
    predict, measured = arm
    noisy = measured + 0.01 * np.random.default_rng(23).standard_normal(measured.size)
    plain = identify(predict, noisy, P_NOMINAL, FREE)
    explicit = identify(predict, noisy, P_NOMINAL, FREE, settings=IdentifySettings(loss="linear", f_scale=7.0))
    np.testing.assert_array_equal(plain.p, explicit.p)
    np.testing.assert_array_equal(plain.cost_history, explicit.cost_history)


# --------------------------------------------------------------------------- #
# Input validation
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"measured": np.zeros((30, 5))}, r"measured must have shape \(M,\), got \(30, 5\)"),
        ({"measured": np.full(150, np.nan)}, r"measured has non-finite values"),
        ({"p_start": np.zeros(7)[:, None]}, r"p_start must have shape \(P,\), got \(7, 1\)"),
        (
            {"p_start": np.array([0, 0, 0, np.inf, 0, 0, 0])},
            r"p_start has non-finite values at indices \[3\]",
        ),
        ({"free": [0, 7]}, r"free indices must lie in \[0, 7\), got \[7\]"),
        ({"free": [-1, 2]}, r"got \[-1\]"),
        ({"free": [0, 1, 1]}, r"free indices must be unique, repeated: \[1\]"),
        ({"free": []}, r"free selects no parameter"),
        ({"free": np.ones(6, dtype=bool)}, r"boolean mask must have shape \(7,\), got \(6,\)"),
        ({"free": [0.0, 1.0]}, r"int indices or be a boolean mask"),
        ({"weights": np.ones(149)}, r"weights must have shape \(M,\) = \(150,\), got \(149,\)"),
        ({"weights": np.r_[0.0, np.ones(149)]}, r"weights must be > 0 .* indices \[0\]"),
        ({"measured": np.zeros(6)}, r"6 free parameters need at least 7 measurements"),
    ],
)
def test_bad_input_raises(arm, kwargs, match):
    predict, measured = arm
    arguments = {"measured": measured, "p_start": P_NOMINAL, "free": FREE, "weights": None}
    arguments.update(kwargs)
    free = arguments.pop("free")
    with pytest.raises(ValueError, match=match):
        identify(predict, arguments.pop("measured"), arguments.pop("p_start"), free, **arguments)


def test_known_covariance_needs_weights_and_fewer_measurements(arm):
    predict, measured = arm
    with pytest.raises(ValueError, match="covariance='known' needs weights"):
        identify(predict, measured, P_NOMINAL, FREE, settings=IdentifySettings(covariance="known"))
    known = IdentifySettings(covariance="known")
    with pytest.raises(ValueError, match="need at least 6 measurements"):
        identify(predict, measured[:5], P_NOMINAL, FREE, weights=np.ones(5), settings=known)


def test_bad_prediction_raises(arm):
    predict, measured = arm

    def short_values(p):
        inner = predict(p)
        return Prediction(inner.values[:-1], inner.jacobian, True)

    def bad_jacobian(p):
        inner = predict(p)
        return Prediction(inner.values, inner.jacobian[:, :6], True)

    def nan_but_valid(p):
        inner = predict(p)
        return Prediction(inner.values * np.nan, inner.jacobian, True)

    with pytest.raises(ValueError, match=r"values must have shape \(150,\), got \(149,\)"):
        identify(short_values, measured, P_NOMINAL, FREE)
    with pytest.raises(ValueError, match=r"jacobian must have shape \(150, 7\), got \(150, 6\)"):
        identify(bad_jacobian, measured, P_NOMINAL, FREE)
    with pytest.raises(ValueError, match="non-finite values .* with valid=True"):
        identify(nan_but_valid, measured, P_NOMINAL, FREE)
    with pytest.raises(TypeError, match="predict must return a Prediction"):
        identify(lambda p: predict(p).values, measured, P_NOMINAL, FREE)


@pytest.mark.parametrize(
    ("factory", "kwargs", "match"),
    [
        (TerminationSettings, {"max_iterations": 0}, "max_iterations must be an int >= 1"),
        (TerminationSettings, {"step_tolerance": -1.0}, "step_tolerance must be a finite"),
        (TerminationSettings, {"residual_tolerance": float("nan")}, "residual_tolerance"),
        (StepControlSettings, {"backtrack_factor": 1.0}, r"backtrack_factor must lie in \(0, 1\)"),
        (StepControlSettings, {"max_halvings": -1}, "max_halvings must be an int >= 0"),
        (StepControlSettings, {"damping_growth": 1.0}, "damping_growth must be > 1"),
        (ScipySettings, {"method": "dogbox"}, "method must be 'trf' or 'lm'"),
        (ScipySettings, {"method": "lm", "loss": "soft_l1"}, "method 'lm' needs loss 'linear'"),
        (ScipySettings, {"loss": "l2"}, "loss must be one of"),
        (ScipySettings, {"ftol": 0.0}, "ftol must be >= machine epsilon"),
        (IdentifySettings, {"method": "newton"}, "method must be 'gauss-newton' or 'scipy'"),
        (IdentifySettings, {"covariance": "sandwich"}, "covariance must be 'estimated' or 'known'"),
        (IdentifySettings, {"singular_rtol": 0.0}, r"singular_rtol must lie in \(0, 1\)"),
        (IdentifySettings, {"loss": "l1"}, "loss must be one of"),
        (IdentifySettings, {"f_scale": 0.0}, "f_scale must be a finite number > 0"),
    ],
)
def test_bad_settings_raise(factory, kwargs, match):
    with pytest.raises(ValueError, match=match):
        factory(**kwargs)


def test_settings_are_frozen():
    settings = IdentifySettings()
    with pytest.raises(AttributeError):
        settings.method = "scipy"  # type: ignore[misc]

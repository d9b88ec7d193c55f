"""Simulation, validation and the study: identification recovers the robot, statistics hold."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from wrenchcal.identify import IdentifySettings, identify
from wrenchcal.jacobian import wrench_predictor
from wrenchcal.robots.medrue import MedRUE
from wrenchcal.simulate import NoiseModel, ParameterErrorModel, actual_parameters, measure
from wrenchcal.study import QUICK, analyse_pool, make_pools
from wrenchcal.validate import errors_against, predicted_position_rms


@pytest.fixture(scope="module")
def small_setup(medrue: MedRUE):
    whole, target = make_pools(medrue, 1500, np.random.default_rng(1))
    ident, blocks = analyse_pool(medrue, whole)
    return whole, target, ident, blocks


def _calibration_set(whole, n: int = 100) -> np.ndarray:
    return whole.q[np.linspace(0, len(whole) - 1, n).astype(int)]


def test_identifiability_finds_the_physical_invariances(small_setup) -> None:
    _, _, ident, _ = small_setup
    assert ident.rank == 27
    no_effect = {e.name for e in ident.eliminated if e.reason == "no effect"}
    assert no_effect == {"dq1", "d5", "x0", "y0", "z0", "alpha0", "xT", "yT", "zT", "alphaT", "betaT", "gammaT"}
    redundant = [e.name for e in ident.eliminated if e.reason == "redundant"]
    assert len(redundant) == 10
    # one parameter of each exact redundancy group is gone: 3 of the lever arm p_G − p_S ...
    lever = {"xG", "yG", "zG", "xS", "yS", "zS"}
    assert len(lever & set(redundant)) == 3
    # ... 3 of the bar length d41 + d42 − d31 − d32, and 4 among anchors and lengths
    assert len({"d31", "d32", "d41", "d42"} & set(redundant)) == 3
    assert len(set(redundant) - lever - {"d31", "d32", "d41", "d42"}) == 4
    # exact ties are broken by the robot's tie preference: the CoG and d41 are identified
    assert {"xG", "yG", "zG", "d41"} <= set(ident.identifiable_names)
    assert not {"xS", "yS", "zS", "d31", "d32", "d42"} & set(ident.identifiable_names)


def test_noise_free_identification_recovers_the_actual_parameters(medrue: MedRUE, small_setup) -> None:
    whole, _, ident, _ = small_setup
    free = np.asarray(ident.identifiable)
    p_actual = actual_parameters(medrue.params.nominal, medrue.params.kinds, free, ParameterErrorModel(), np.random.default_rng(2))
    q = _calibration_set(whole)
    truth = medrue.forward(q, p_actual).wrench.reshape(-1)
    result = identify(wrench_predictor(medrue, q), truth, medrue.params.nominal, free)
    assert result.success, result.message
    np.testing.assert_allclose(result.p[free], p_actual[free], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(np.delete(result.p, free), np.delete(p_actual, free))


@pytest.mark.slow
def test_estimator_errors_agree_with_its_covariance(medrue: MedRUE, small_setup) -> None:
    """Over seeded noise draws, (p̂ − p)ᵀ Σ⁻¹ (p̂ − p) averages the number of parameters (chi-square)."""
    from scipy import stats as sps

    whole, _, ident, _ = small_setup
    free = np.asarray(ident.identifiable)
    rng = np.random.default_rng(3)
    p_actual = actual_parameters(medrue.params.nominal, medrue.params.kinds, free, ParameterErrorModel(), rng)
    q = _calibration_set(whole)
    # low noise keeps the problem in its linear regime: at ±0.3 N the first-order
    # covariance underestimates the spread (mean Mahalanobis² ≈ 31 for k = 27 was
    # observed), the nonlinearity of the five-bars at mm-size errors
    noise = NoiseModel(force_bound=0.03, torque_bound=0.006, samples=4)
    sigma_mean = noise.sigma / np.sqrt(noise.samples)
    weights = np.tile(1.0 / sigma_mean, len(q))
    settings = IdentifySettings(covariance="known")
    draws = 40
    d2 = []
    for _ in range(draws):
        m = measure(medrue, q, p_actual, noise, rng)
        result = identify(wrench_predictor(medrue, q), m.mean.reshape(-1), medrue.params.nominal, free, weights=weights, settings=settings)
        assert result.success
        err = result.p[free] - p_actual[free]
        d2.append(err @ np.linalg.solve(result.covariance, err))
    k = len(free)
    total = float(np.sum(d2))  # chi-square with draws·k degrees of freedom if the covariance is right
    low, high = sps.chi2.ppf([0.001, 0.999], draws * k)
    assert low < total < high, (total / draws, k)


def test_measurements_have_the_requested_noise(medrue: MedRUE, small_setup) -> None:
    whole, _, _, _ = small_setup
    noise = NoiseModel(samples=400)
    m = measure(medrue, whole.q[:20], medrue.params.nominal, noise, np.random.default_rng(4))
    residual = (m.samples - m.true[:, None, :]).reshape(-1, 6)
    np.testing.assert_allclose(residual.std(axis=0, ddof=1), [1 / 3] * 3 + [0.2 / 3] * 3, rtol=0.03)
    np.testing.assert_allclose(m.mean, m.samples.mean(axis=1))
    assert noise.scaled(0.2).torque_bound == pytest.approx(0.04)


def test_actual_parameters_only_perturb_what_is_asked(medrue: MedRUE, small_setup) -> None:
    _, _, ident, _ = small_setup
    free = np.asarray(ident.identifiable)
    nominal = medrue.params.nominal
    p = actual_parameters(nominal, medrue.params.kinds, free, ParameterErrorModel(), np.random.default_rng(5))
    fixed = np.setdiff1d(np.arange(len(nominal)), free)
    np.testing.assert_array_equal(p[fixed], nominal[fixed])
    lengths = np.array([k == "length" for k in medrue.params.kinds])
    assert np.all(np.abs((p - nominal)[lengths]) <= 2e-3)
    assert np.all(np.abs((p - nominal)[~lengths]) <= np.radians(1.0) + 1e-15)
    p_all = actual_parameters(nominal, medrue.params.kinds, free, ParameterErrorModel(which="all"), np.random.default_rng(5))
    assert np.count_nonzero(p_all[fixed] != nominal[fixed]) >= len(fixed) - 1  # m has no error by default
    with pytest.raises(ValueError, match="which"):
        actual_parameters(nominal, medrue.params.kinds, free, ParameterErrorModel(which="some"), np.random.default_rng(5))  # type: ignore[arg-type]


def test_validation_errors_and_predicted_limit(medrue: MedRUE, small_setup, perturbed_params) -> None:
    whole, _, ident, _ = small_setup
    q = whole.q[:50]
    errors = errors_against(medrue, q, medrue.params.nominal, perturbed_params)
    direct = medrue.forward(q).position - medrue.forward(q, perturbed_params).position
    np.testing.assert_allclose(errors.position, direct)
    np.testing.assert_allclose(errors.position_norm, np.linalg.norm(direct, axis=1))
    zero = errors_against(medrue, q, perturbed_params, perturbed_params)
    assert np.all(zero.position_norm == 0) and np.all(zero.force_norm == 0)
    # predicted RMS error equals sqrt(trace(J Σ Jᵀ)): check against a direct Monte Carlo of Σ
    free = np.asarray(ident.identifiable)
    rng = np.random.default_rng(6)
    a = rng.normal(size=(len(free), len(free))) * 1e-4
    cov = a @ a.T
    predicted = predicted_position_rms(medrue, q, medrue.params.nominal, free, cov)
    jx = medrue.jacobians(q).d_position[:, :, free]
    np.testing.assert_allclose(predicted, np.sqrt(np.einsum("nik,kl,nil->n", jx, cov, jx)), rtol=1e-12)


def test_pools_are_valid_disjoint_and_uniform(medrue: MedRUE, small_setup) -> None:
    from scipy import stats as sps

    from wrenchcal.workspace import disjoint

    whole, target, _, _ = small_setup
    assert len(whole) == 1500 and len(target) == 336
    assert medrue.forward(whole.q).valid.all() and medrue.forward(target.q).valid.all()
    assert disjoint(whole, target)
    np.testing.assert_allclose(medrue.forward(whole.q).position, whole.position, atol=1e-9)
    config = medrue.config["pools"]["whole"]
    # positions on each layer are uniform in the rectangle: KS test of x and y against the uniform law
    per_position = config["orientations_per_position"]
    positions = whole.position[::per_position]
    for axis, key in ((0, "x_mm"), (1, "y_mm")):
        low, high = (v * 1e-3 for v in config[key])
        assert sps.kstest(positions[:, axis], "uniform", args=(low, high - low)).pvalue > 1e-3
    assert sorted(np.unique(np.round(whole.position[:, 2] * 1e3, 9))) == sorted(config["layers_z_mm"])
    # the same seed gives the same pools
    again, _ = make_pools(medrue, 1500, np.random.default_rng(1))
    np.testing.assert_array_equal(again.q, whole.q)


def test_quick_settings_are_small() -> None:
    assert QUICK.pool_size == 4000 and QUICK.monte_carlo <= 5
    with pytest.raises(ValueError, match="unknown observability index"):
        replace(QUICK, indices=("O1", "O9"))
    with pytest.raises(ValueError, match="pool_size"):
        replace(QUICK, pool_size=50)


@pytest.mark.slow
def test_study_covariances_match_the_spread_of_the_estimator(medrue: MedRUE, small_setup) -> None:
    """The sandwich covariance of the unweighted estimator predicts its Monte Carlo spread; the CRB is smaller."""
    from scipy import stats as sps

    from wrenchcal.study import _covariances

    whole, _, ident, _ = small_setup
    free = np.asarray(ident.identifiable)
    rng = np.random.default_rng(9)
    p_actual = actual_parameters(medrue.params.nominal, medrue.params.kinds, free, ParameterErrorModel(), rng)
    q = _calibration_set(whole, 60)
    noise = NoiseModel(force_bound=0.03, torque_bound=0.006, samples=4)
    sigma_mean = noise.sigma / np.sqrt(noise.samples)
    estimator, crb = _covariances(medrue, q, p_actual, free, sigma_mean, weighted=False)
    weighted_est, weighted_crb = _covariances(medrue, q, p_actual, free, sigma_mean, weighted=True)
    np.testing.assert_array_equal(weighted_est, weighted_crb)
    # the CRB is a lower bound: estimator − CRB is positive semi-definite
    assert np.linalg.eigvalsh(estimator - crb).min() > -1e-9 * np.abs(estimator).max()
    draws, d2 = 30, []
    for _ in range(draws):
        m = measure(medrue, q, p_actual, noise, rng)
        result = identify(wrench_predictor(medrue, q), m.mean.reshape(-1), medrue.params.nominal, free)
        err = result.p[free] - p_actual[free]
        d2.append(err @ np.linalg.solve(estimator, err))
    low, high = sps.chi2.ppf([0.001, 0.999], draws * len(free))
    assert low < float(np.sum(d2)) < high

"""The simulation study of the paper (§4–5, Tables 1–6, Figures 4, 6–8), and beyond.

Stages, each timed:

1. pools Ω (whole workspace) and Ω_t (target), :mod:`wrenchcal.workspace`;
2. the wrench Jacobian over Ω at nominal and the identifiable set (§4.1);
3. DETMAX selection of ``n`` calibration configurations for each of O1–O5;
4. one simulated robot (the paper draws one): actual parameters, measurements
   without and with noise, identification (§4.2) — Table 1;
5. validation on Ω_w (Ω minus the chosen configurations) and Ω_t, before and
   after (§4.3) — Tables 2–3, Figures 7–8, the shares within mean ± 2·std;
6. the five indices compared on that robot — Table 4, with KS normality, ANOVA
   and Bonferroni-corrected t-tests — Table 5;
7. the noise levels ±0.2 … ±1 N — Table 6;
8. the physical limit beside every result: the covariance of the estimator (the
   "sandwich" of the unweighted least squares the paper uses) and the
   Cramér–Rao bound (inverse Fisher information with the known noise), mapped to
   a predicted RMS position error at every validation configuration;
9. a Monte Carlo over ``K`` simulated robots, so every headline figure has a
   spread — each robot calibrated from every index's selection with the same noise
   pattern, so the indices are compared on matched robots (paired tests) — and a run
   with errors on all 49 parameters (what the wrench cannot see stays after
   calibration).

The task index I (:data:`wrenchcal.design.INDEX_I`: DETMAX minimising the mean
predicted TCP position variance over target configurations, by default Ω_t) is
compared with O1–O5 the same way when it is in ``settings.indices`` (it is by
default; chosen on the noise-weighted rows, each wrench row divided by its axis'
noise σ of one averaged reading as the Cramér–Rao bound weighs it, O1–O5 on the
paper's unweighted rows): its selection, the predicted Ω_t error of every selection before any
robot is drawn (:attr:`Selection.predicted_target_rms`), Table 4 and the paired
Monte Carlo. Table 5 keeps the paper's five indices.

Randomness: one :class:`numpy.random.SeedSequence` from the seed, spawned into
independent streams per purpose, so a seed gives the same study.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal import stats
from wrenchcal.design import INDEX_I, select_configurations
from wrenchcal.executor import map_tasks
from wrenchcal.identifiability import IdentifiabilityResult
from wrenchcal.identify import IdentificationResult, IdentifySettings, identify
from wrenchcal.jacobian import ScaledBlocks, analyse_pool, noise_weighted_blocks, wrench_predictor  # analyse_pool: re-exported, its home is jacobian
from wrenchcal.observability import INDEX_NAMES, indices_of_jacobian
from wrenchcal.robots.base import Robot
from wrenchcal.simulate import Measurements, NoiseModel, ParameterErrorModel, actual_parameters, measure
from wrenchcal.validate import Errors, errors_between, predicted_position_rms
from wrenchcal.workspace import ConfigurationPool, make_pools

Array = NDArray[np.float64]

STUDY_INDEX_NAMES: tuple[str, ...] = (*INDEX_NAMES, INDEX_I)
"""Indices the MedRUE study can compare: the paper's O1–O5 and the task index I."""


@dataclass(frozen=True)
class StudySettings:
    """Settings of the simulation study.

    Attributes
    ----------
    seed : int
        Seed of every random stream.
    n_calibration : int
        Calibration configurations chosen from Ω (paper: 100).
    pool_size : int or None
        Configurations in Ω; None takes the robot's workspace data (40,000).
    indices : tuple of str
        Indices compared (Table 4, the paired Monte Carlo): of
        :data:`STUDY_INDEX_NAMES`; default O1–O5 and the task index I.
    selection_index : str
        Index whose selection is the headline calibration (paper: O1).
    noise : NoiseModel
        Sensor noise of the headline study (paper: ±1 N, ±0.2 N·m, 100 samples).
    noise_levels : tuple of float
        Force bounds of Table 6, N (torque bound in proportion).
    errors : ParameterErrorModel
        Errors of the simulated actual robot (paper: ±2 mm, ±1°, identifiable only).
    monte_carlo : int
        Simulated robots K of the Monte Carlo.
    weighted : bool
        Weight the residuals by 1/σ of each axis (the paper does not).
    identify : IdentifySettings
        Solver settings.
    quick : bool
        Marks the reduced ``--quick`` study in its outputs.
    """

    seed: int = 0
    n_calibration: int = 100
    pool_size: int | None = None
    indices: tuple[str, ...] = STUDY_INDEX_NAMES
    selection_index: str = "O1"
    noise: NoiseModel = field(default_factory=NoiseModel)
    noise_levels: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    errors: ParameterErrorModel = field(default_factory=ParameterErrorModel)
    monte_carlo: int = 20
    weighted: bool = False
    identify: IdentifySettings = field(default_factory=IdentifySettings)
    quick: bool = False

    def __post_init__(self) -> None:
        if self.n_calibration < 1:
            raise ValueError(f"n_calibration must be >= 1, got {self.n_calibration}")
        if self.pool_size is not None and self.pool_size <= self.n_calibration:
            raise ValueError(f"pool_size ({self.pool_size}) must exceed n_calibration ({self.n_calibration})")
        unknown = [name for name in self.indices if name not in STUDY_INDEX_NAMES]
        if unknown:
            raise ValueError(f"unknown observability index: {', '.join(unknown)} (known: {', '.join(STUDY_INDEX_NAMES)})")
        if len(set(self.indices)) != len(self.indices):
            raise ValueError(f"indices repeat a name: {self.indices}")
        if self.selection_index not in self.indices:
            raise ValueError(f"selection_index {self.selection_index!r} must be one of indices {self.indices}")
        if self.monte_carlo < 0:
            raise ValueError(f"monte_carlo must be >= 0, got {self.monte_carlo}")


#: The ``--quick`` study: a 4,000-configuration pool and 3 Monte Carlo robots.
QUICK = StudySettings(pool_size=4000, monte_carlo=3, quick=True)


@dataclass(frozen=True)
class Calibration:
    """One identification of one simulated robot and its validation.

    Attributes
    ----------
    chosen : ndarray of int, shape (n,)
        Indices into Ω of the calibration configurations.
    p_actual : ndarray, shape (P,)
        The simulated robot.
    measurements : Measurements
    result : IdentificationResult
    before_whole, after_whole, before_target, after_target : Errors
        Errors on Ω_w and Ω_t with nominal and identified parameters.
    estimator_covariance : ndarray, shape (k, k)
        Covariance of the estimator actually used (sandwich form), SI.
    crb_covariance : ndarray, shape (k, k)
        Cramér–Rao bound: inverse Fisher information with the known noise, SI.
    predicted_whole, predicted_target : dict of str to ndarray, shape (N,)
        Predicted RMS composed position error per configuration, m, under
        ``"estimator"`` and ``"crb"``.
    """

    chosen: NDArray[np.intp]
    p_actual: Array
    measurements: Measurements
    result: IdentificationResult
    before_whole: Errors
    after_whole: Errors
    before_target: Errors
    after_target: Errors
    estimator_covariance: Array
    crb_covariance: Array
    predicted_whole: dict[str, Array]
    predicted_target: dict[str, Array]


@dataclass
class StageTimes:
    """Wall time of each stage, s, in order."""

    seconds: dict[str, float] = field(default_factory=dict)
    _start: float = field(default_factory=time.perf_counter)
    _current: str | None = None

    def start(self, name: str) -> None:
        self.stop()
        self._current, self._start = name, time.perf_counter()

    def stop(self) -> None:
        if self._current is not None:
            self.seconds[self._current] = time.perf_counter() - self._start
            self._current = None


@dataclass(frozen=True)
class IndexRun:
    """What the Monte Carlo keeps of one calibration per index: RMS position errors after, mm, and convergence."""

    target_rms_mm: float
    whole_rms_mm: float
    converged: bool

    @staticmethod
    def of(cal: "Calibration") -> "IndexRun":
        return IndexRun(
            float(np.sqrt(np.mean(cal.after_target.position_norm**2)) * 1e3),
            float(np.sqrt(np.mean(cal.after_whole.position_norm**2)) * 1e3),
            bool(cal.result.success),
        )


@dataclass(frozen=True)
class Selection:
    """A DETMAX selection for one index.

    Attributes
    ----------
    index : str
    chosen : ndarray of int, shape (n,)
        Indices into Ω.
    history : ndarray, shape (iterations + 1,)
        The index after every excursion (for I: ``sqrt(phi)``, non-increasing).
    final_indices : dict of str to float
        O1–O5 of the chosen design.
    seconds : float
        Wall time of the selection (not written to files).
    predicted_target_rms : dict of str to float
        Predicted RMS composed position error over Ω_t after calibrating from this
        selection, m, at nominal parameters and the study's noise, before any robot
        is drawn: under ``"crb"`` (Cramér–Rao bound, weights 1/σ) and
        ``"estimator"`` (the covariance of the estimator the study uses).
    """

    index: str
    chosen: NDArray[np.intp]
    history: Array
    final_indices: dict[str, float]
    seconds: float
    predicted_target_rms: dict[str, float]

    @property
    def value(self) -> float:
        """The index value of the chosen design: ``final_indices[index]``, for I ``sqrt(phi)``."""
        return float(self.history[-1]) if self.index == INDEX_I else self.final_indices[self.index]


@dataclass
class Study:
    """Everything the study computed; the report turns it into files."""

    settings: StudySettings
    robot: Robot
    whole: ConfigurationPool
    target: ConfigurationPool
    identifiability: IdentifiabilityResult
    blocks: ScaledBlocks
    selections: dict[str, Selection]
    headline: Calibration
    noise_free: IdentificationResult
    by_index: dict[str, Calibration]
    by_noise: dict[float, Calibration]
    all_parameters: Calibration
    monte_carlo: list[Calibration]
    monte_carlo_by_index: dict[str, list["IndexRun"]]
    times: StageTimes
    task_target_q: Array | None = None
    """Index I's target configurations (T, n_joints), SI; None when I is not compared."""
    task_target_source: str = "omega_t"
    """Where they come from: ``"omega_t"`` (the study's Ω_t) or the name of the ``--target`` file."""


StageCallback = Callable[[str], None]
#: ``on_progress(label, done, total, note)``; ``total = 0`` when the end is not known in advance.
ProgressCallback = Callable[[str, int, int, str], None]


def _streams(seed: int) -> dict[str, np.random.Generator]:
    names = ("pools", "selection", "robot", "noise", "noise_free", "by_index", "by_noise", "all_parameters", "monte_carlo")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {name: np.random.default_rng(child) for name, child in zip(names, children)}


def _covariances(robot: Robot, q: Array, p: Array, free: NDArray[np.intp], sigma_mean: Array, weighted: bool) -> tuple[Array, Array]:
    """Estimator (sandwich) and Cramér–Rao covariances of the free parameters.

    ``sigma_mean`` (6,) is the noise of one averaged reading per axis.
    """
    jac = robot.wrench_jacobians(q, p)[1][:, :, free].reshape(-1, len(free))
    variance = np.tile(sigma_mean**2, q.shape[0])
    fisher = jac.T @ (jac / variance[:, None])
    crb = cast(Array, np.linalg.inv(fisher))  # numpy's stubs widen inv's float64 to floating
    if weighted:
        return crb, crb
    normal_inv = cast(Array, np.linalg.inv(jac.T @ jac))
    return normal_inv @ (jac.T @ (jac * variance[:, None])) @ normal_inv, crb


def predicted_target_error(robot: Robot, q_cal: Array, target_q: Array, free: NDArray[np.intp], noise: NoiseModel, weighted: bool) -> dict[str, float]:
    """Predicted RMS position error over ``target_q`` (T, n_joints) after calibrating from ``q_cal`` (n, n_joints), m.

    First order at nominal parameters: the covariances of :func:`_covariances` at
    ``noise`` (the mean of ``noise.samples`` readings per configuration), mapped by
    :func:`wrenchcal.validate.predicted_position_rms` and aggregated as
    ``sqrt(mean(pred²))`` over the targets. Keys ``"crb"`` and ``"estimator"``;
    zeros without noise.
    """
    sigma_mean = noise.sigma / np.sqrt(noise.samples)
    if not np.all(sigma_mean > 0):
        return {"crb": 0.0, "estimator": 0.0}
    nominal = robot.params.nominal
    estimator, crb = _covariances(robot, q_cal, nominal, free, sigma_mean, weighted)
    predicted = predicted_position_rms(robot, target_q, nominal, free, {"estimator": estimator, "crb": crb})
    return {name: float(np.sqrt(np.mean(predicted[name] ** 2))) for name in ("crb", "estimator")}


def calibrate_simulated(
    robot: Robot,
    whole: ConfigurationPool,
    target: ConfigurationPool,
    chosen: NDArray[np.intp],
    free: NDArray[np.intp],
    p_actual: Array,
    noise: NoiseModel,
    settings: StudySettings,
    rng: np.random.Generator,
    standard_normal: Array | None = None,
    predict_errors: bool = True,
) -> Calibration:
    """Measure a simulated robot at the chosen configurations, identify it, validate it.

    ``standard_normal`` (n, samples, 6), if given, is the unit noise pattern to use
    (see :func:`wrenchcal.simulate.measure`). ``predict_errors=False`` skips the
    predicted errors (their dicts are then empty) and the covariances (zeros).
    """
    q_cal = whole.q[chosen]
    measurements = measure(robot, q_cal, p_actual, noise, rng, standard_normal)
    sigma_mean = measurements.sigma / np.sqrt(noise.samples)
    weights = np.tile(1.0 / sigma_mean, len(chosen)) if settings.weighted and np.all(sigma_mean > 0) else None
    result = identify(
        wrench_predictor(robot, q_cal), measurements.mean.reshape(-1), robot.params.nominal, free, weights=weights, settings=settings.identify
    )
    rest = np.setdiff1d(np.arange(len(whole)), chosen)
    nominal = robot.params.nominal
    est_cov = crb_cov = np.zeros((len(free), len(free)))
    predicted: dict[str, dict[str, Array]] = {"whole": {}, "target": {}}
    if predict_errors:
        if np.all(sigma_mean > 0):
            est_cov, crb_cov = _covariances(robot, q_cal, result.p, free, sigma_mean, settings.weighted)
        for name, pool_q in (("whole", whole.q[rest]), ("target", target.q)):
            predicted[name] = predicted_position_rms(robot, pool_q, result.p, free, {"estimator": est_cov, "crb": crb_cov})
    actual_whole, actual_target = robot.forward(whole.q[rest], p_actual), robot.forward(target.q, p_actual)
    return Calibration(
        chosen=np.asarray(chosen),
        p_actual=p_actual,
        measurements=measurements,
        result=result,
        before_whole=errors_between(robot.forward(whole.q[rest], nominal), actual_whole),
        after_whole=errors_between(robot.forward(whole.q[rest], result.p), actual_whole),
        before_target=errors_between(robot.forward(target.q, nominal), actual_target),
        after_target=errors_between(robot.forward(target.q, result.p), actual_target),
        estimator_covariance=est_cov,
        crb_covariance=crb_cov,
        predicted_whole=predicted["whole"],
        predicted_target=predicted["target"],
    )


@dataclass(frozen=True)
class MonteCarloContext:
    """What every Monte Carlo robot's calibrations share (:func:`monte_carlo_robot`; sent once to each worker).

    Attributes
    ----------
    robot : Robot
    whole, target : ConfigurationPool
    chosen : dict of str to ndarray of int
        Each index's selection (indices into Ω).
    free : ndarray of int
        The identifiable parameters.
    settings : StudySettings
    """

    robot: Robot
    whole: ConfigurationPool
    target: ConfigurationPool
    chosen: dict[str, NDArray[np.intp]]
    free: NDArray[np.intp]
    settings: StudySettings


def monte_carlo_robot(context: MonteCarloContext, draw: tuple[Array, Array]) -> tuple[Calibration, dict[str, IndexRun]]:
    """One Monte Carlo robot: its calibration from the headline selection, and from every index's (paired).

    ``draw`` is the robot ``p_actual`` (P,) and its unit noise pattern (n, samples, 6);
    the other indices' selections reuse the noise pattern of the headline recording.
    """
    robot, whole, target, free, settings = context.robot, context.whole, context.target, context.free, context.settings
    p_k, unit_noise = draw
    unused = np.random.default_rng(0)  # every draw is given: calibrate_simulated draws nothing from it
    head = settings.selection_index
    cal = calibrate_simulated(robot, whole, target, context.chosen[head], free, p_k, settings.noise, settings, unused, unit_noise)
    pattern = cal.measurements.unit_noise
    runs = {
        name: IndexRun.of(
            cal if name == head else calibrate_simulated(robot, whole, target, chosen, free, p_k, settings.noise, settings, unused, pattern, predict_errors=False)
        )
        for name, chosen in context.chosen.items()
    }
    return cal, runs


def run_study(
    robot: Robot,
    settings: StudySettings,
    on_stage: StageCallback | None = None,
    on_progress: ProgressCallback | None = None,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    task_target_q: Array | None = None,
    task_target_source: str = "omega_t",
) -> Study:
    """Run the whole simulation study (see the module docstring).

    The Monte Carlo's calibrations run through :func:`wrenchcal.executor.map_tasks`
    on ``workers`` processes or a Dask ``scheduler``; the results do not depend on it.
    ``task_target_q`` (T, n_joints), SI, are index I's target configurations
    (default: Ω_t; ``task_target_source`` names them in the results); every
    error the study reports stays on Ω_w and Ω_t.
    """
    times = StageTimes()
    streams = _streams(settings.seed)

    def stage(name: str) -> None:
        times.start(name)
        if on_stage is not None:
            on_stage(name)

    def progress(label: str) -> Callable[[int, int], None] | None:
        return None if on_progress is None else (lambda done, total: on_progress(label, done, total, ""))

    stage("pools")
    whole, target = make_pools(robot, settings.pool_size, streams["pools"], progress("pool"))

    stage("identifiability")
    ident, blocks = analyse_pool(robot, whole, progress("jacobian"))
    free = blocks.free
    nominal = robot.params.nominal

    targets = None
    task_blocks = blocks
    if INDEX_I in settings.indices:
        from wrenchcal.plan import task_weight

        targets = target.q if task_target_q is None else np.asarray(task_target_q, dtype=float)
        sigma_mean = settings.noise.sigma / np.sqrt(settings.noise.samples)
        if np.all(sigma_mean > 0):  # the rows the Cramér–Rao bound weighs (without noise: the paper's rows)
            task_blocks = noise_weighted_blocks(blocks, sigma_mean)
    selections: dict[str, Selection] = {}
    for name in settings.indices:
        stage(f"selection {name}")
        start = time.perf_counter()
        detmax_progress = None if on_progress is None else (lambda it, value, n=name: on_progress(f"DETMAX {n}", it, 0, f"{n} = {value:.6g}"))
        weight = None if name != INDEX_I or targets is None else task_weight(robot, name, targets, task_blocks)
        design_blocks = blocks if weight is None else task_blocks
        chosen = select_configurations(design_blocks.blocks, settings.n_calibration, index=name, rng=streams["selection"], progress=detmax_progress, target=weight)
        rows = np.asarray(chosen.indices, dtype=np.intp)
        # Table 4 measures every design on the paper's rows
        observability = chosen.observability if weight is None else indices_of_jacobian(blocks.blocks[rows].reshape(-1, blocks.blocks.shape[2]), len(rows))
        final = observability.as_dict()
        predicted = predicted_target_error(robot, whole.q[rows], target.q, free, settings.noise, settings.weighted)
        selections[name] = Selection(name, rows, np.asarray(chosen.history, dtype=float), final, time.perf_counter() - start, predicted)

    stage("headline calibration")
    p_actual = actual_parameters(nominal, robot.params.kinds, free, settings.errors, streams["robot"])
    head_chosen = selections[settings.selection_index].chosen
    headline = calibrate_simulated(robot, whole, target, head_chosen, free, p_actual, settings.noise, settings, streams["noise"])
    noise_free = calibrate_simulated(
        robot, whole, target, head_chosen, free, p_actual, replace(settings.noise, force_bound=0.0, torque_bound=0.0, samples=1), settings, streams["noise_free"]
    ).result

    stage("indices compared")
    by_index = {
        name: headline if name == settings.selection_index else calibrate_simulated(robot, whole, target, sel.chosen, free, p_actual, settings.noise, settings, streams["by_index"])
        for name, sel in selections.items()
    }

    stage("noise levels")
    # common random numbers: every level scales the headline's noise pattern, so the
    # rows differ by the noise level only (and the ±1 N row is the headline)
    pattern = headline.measurements.unit_noise
    by_noise = {
        level: calibrate_simulated(robot, whole, target, head_chosen, free, p_actual, settings.noise.scaled(level), settings, streams["by_noise"], pattern)
        for level in settings.noise_levels
    }

    stage("errors on all parameters")
    p_all = actual_parameters(nominal, robot.params.kinds, free, replace(settings.errors, which="all"), streams["all_parameters"])
    all_parameters = calibrate_simulated(robot, whole, target, head_chosen, free, p_all, settings.noise, settings, streams["all_parameters"])

    stage("monte carlo")
    # every robot and its noise drawn here, in the order of one serial stream, so that
    # the robots are the same whatever runs their calibrations (wrenchcal.executor)
    draws = []
    for _ in range(settings.monte_carlo):
        p_k = actual_parameters(nominal, robot.params.kinds, free, settings.errors, streams["monte_carlo"])
        draws.append((p_k, streams["monte_carlo"].standard_normal((len(head_chosen), settings.noise.samples, 6))))
    report = progress("Monte Carlo")
    finished = [0]

    def on_done(position: int) -> None:
        finished[0] += 1
        if report is not None:
            report(finished[0], settings.monte_carlo)

    context = MonteCarloContext(robot, whole, target, {name: sel.chosen for name, sel in selections.items()}, free, settings)
    runs = map_tasks(monte_carlo_robot, draws, workers, scheduler, shared=context, on_done=on_done)
    monte_carlo = [cal for cal, _ in runs]
    by_index_mc: dict[str, list[IndexRun]] = {name: [index_runs[name] for _, index_runs in runs] for name in selections}
    times.stop()
    return Study(
        settings, robot, whole, target, ident, blocks, selections, headline, noise_free, by_index, by_noise, all_parameters, monte_carlo, by_index_mc, times,
        targets, task_target_source if targets is not None else "omega_t",
    )


def summary_before_after(before: Array, after: Array) -> dict[str, dict[str, float | None]]:
    """Table 2/3 rows: before, after and improvement % of a composed error."""
    b, a = stats.error_summary(before), stats.error_summary(after)
    return {"before": b.as_dict(), "after": a.as_dict(), "improvement_percent": stats.improvement_percent(b, a).as_dict()}

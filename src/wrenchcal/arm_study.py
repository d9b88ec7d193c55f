"""The simulation study for a serial arm (``wrenchcal reproduce --robot ur5e``).

What gravity-only calibration can do for an arm that leaves the factory within
its tolerances and carries a payload nobody has weighed. Stages, each a function
of arrays and frozen dataclasses (no files, no terminal):

1. **pools** — Ω (``pool_size`` configurations) and Ω_t (the robot's target
   pool) from the robot's workspace sampler;
2. **identifiability** — the augmented model ``x = (p, b)`` (kinematic and core
   parameters, 6 sensor biases) over Ω: the wrench Jacobian at nominal, its
   identifiable set with the robot's tie preference
   (:func:`~wrenchcal.jacobian.identifiability_with_ties`) and the physical reason
   of every eliminated parameter;
3. **selection** — DETMAX on O1 of ``n_poses`` configurations of Ω on the scaled
   Jacobian blocks of the identifiable set;
4. **Monte Carlo** — ``robots`` simulated arms: kinematic, mounting and sensor
   rotation parameters nominal + normal errors (σ 0.1 mm on lengths, 0.02° on
   angles, factory tolerances), tool mass nominal ±10 % and centre of gravity
   ±10 mm (uniform: the payload is unknown), bias ±2 N / ±0.1 N·m (uniform); a
   simulated recording at the chosen poses (``samples`` per pose, normal noise
   σ_F, σ_T per axis per sample, no spikes or pulls by default) through
   :func:`wrenchcal.simulate.simulate_recording`, calibrated by the users' path
   (:func:`wrenchcal.calibrate.prepare`, :func:`wrenchcal.calibrate.calibrate`);
5. **errors on Ω_t** per robot, before (nominal model) and after (calibrated):
   TCP orientation error ``∠(R_model R_actualᵀ)``, the same with the rotation
   about the vertical removed (swing–twist, :func:`swing_angle`), TCP position
   error, payload and bias errors; the **floor** is the error that stays with
   infinitely many noise-free readings (:func:`floor_parameters`); predicted RMS
   errors from the calibration's covariance and from the Cramér–Rao bound;
6. **sensor calibration matrix** — one robot recorded through ``(I + E)`` with
   ``E`` of relative size ε (:func:`sensor_matrix_error`);
7. **task indices** — DETMAX on I_orient (TCP orientation; and I, TCP position,
   when asked) over target configurations (default Ω_t) beside O1, chosen on the
   noise-weighted rows (each wrench row divided by its axis' σ of one averaged
   pose, as the Cramér–Rao bound weighs it; O1 on the paper's rows): each selection's predicted
   Ω_t errors at nominal (Cramér–Rao bound at the study's noise), and every Monte
   Carlo robot recorded again at each selection's poses, with the same draws
   (the robot, its bias and the recording's random stream), and calibrated: the
   indices are compared on matched robots (:class:`IndexRun`, paired tests in the
   report).

Randomness: one :class:`numpy.random.SeedSequence` from the seed, spawned into
independent streams per purpose (pools, selection, robots, recordings, sensor
matrix); every robot has its own child stream for its parameters and its own for
its recording, so robot ``k`` is the same whatever the number of robots.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal.calibrate import BIAS_NAMES, CalibrationOutcome, PreparedData, calibrate, prepare
from wrenchcal.design import INDEX_I_ORIENT, TASK_INDEX_NAMES, select_configurations
from wrenchcal.executor import map_tasks
from wrenchcal.identifiability import IdentifiabilityResult
from wrenchcal.identify import Prediction, identify
from wrenchcal.jacobian import ScaledBlocks, noise_weighted_blocks, robot_identifiability, scaled_blocks
from wrenchcal.observability import indices_of_jacobian
from wrenchcal.robots.base import ForwardResult, GravityRobot
from wrenchcal.robots.core import CENTRE_OF_GRAVITY, MASS, MOUNTING_ROTATION, SENSOR_ROTATION
from wrenchcal.rotations import quaternion_from_rotation, rotation_angle  # noqa: F401  (rotation_angle re-exported)
from wrenchcal.simulate import RecordingModel, simulate_recording
from wrenchcal.study import StageTimes
from wrenchcal.tool_orientation import cog_in_sensor_frame, tool_angular_jacobian  # noqa: F401  (re-exported from wrenchcal.arm_study)
from wrenchcal.workspace import make_pools
from wrenchcal.validate import predicted_position_rms
from wrenchcal.workspace import ConfigurationPool

Array = NDArray[np.float64]

#: Rank of the augmented model found by an independent study (minimal DH models).
INDEPENDENT_RANK: dict[str, tuple[int, int]] = {"ur5e": (24, 45), "panda": (26, 47)}


@dataclass(frozen=True)
class Tolerances:
    """How a simulated arm and its payload differ from the drawing.

    Attributes
    ----------
    length_sigma : float
        Standard deviation of the normal error of every kinematic length, m (0.1 mm).
    angle_sigma : float
        Standard deviation on every kinematic angle and on the mounting and
        sensor-rotation angles, rad (0.02°).
    mass_relative : float
        Half-width of the uniform relative error of the tool mass (±10 %).
    cog_half_width : float
        Half-width of the uniform error of each centre-of-gravity coordinate, m (±10 mm).
    bias_force, bias_torque : float
        Half-widths of the uniform sensor bias, N and N·m (±2 N, ±0.1 N·m).

    The sensor's position on the flange keeps its drawing value: the wrench sees
    it only through ``p_G − p_S`` (the centre of gravity carries it) and it also
    places the tool centre, which no wrench can check.
    """

    length_sigma: float = 1e-4
    angle_sigma: float = math.radians(0.02)
    mass_relative: float = 0.10
    cog_half_width: float = 0.010
    bias_force: float = 2.0
    bias_torque: float = 0.1


@dataclass(frozen=True)
class ArmStudySettings:
    """Settings of the arm study.

    Attributes
    ----------
    seed : int
        Seed of every random stream.
    pool_size : int
        Configurations of Ω.
    n_poses : int
        Calibration poses chosen by DETMAX (O1).
    robots : int
        Simulated robots K of the Monte Carlo (≥ 1).
    samples : int
        Samples per pose.
    sigma_force, sigma_torque : float
        Noise per axis per sample, N and N·m (ATI Mini45-like: 0.05 N, 0.0025 N·m).
    spike_fraction, pulled_configurations : float, int
        Spikes and cable pulls of the simulated recording (none by default).
    tolerances : Tolerances
    sensor_matrix_levels : tuple of float
        Relative sizes ε of the sensor calibration-matrix error (0, 0.1 %, 0.3 %, 1 %).
    task_indices : tuple of str
        Task indices compared with O1 (:data:`wrenchcal.design.TASK_INDEX_NAMES`;
        default I_orient: I, the TCP position, is added on request — gravity
        cannot see an arm's translations, and its DETMAX is the costliest;
        empty: O1 only).
    quick : bool
        Marks the reduced ``--quick`` study in its outputs.
    """

    seed: int = 0
    pool_size: int = 40000
    n_poses: int = 60
    robots: int = 20
    samples: int = 30
    sigma_force: float = 0.05
    sigma_torque: float = 0.0025
    spike_fraction: float = 0.0
    pulled_configurations: int = 0
    tolerances: Tolerances = field(default_factory=Tolerances)
    sensor_matrix_levels: tuple[float, ...] = (0.0, 1e-3, 3e-3, 1e-2)
    task_indices: tuple[str, ...] = (INDEX_I_ORIENT,)
    quick: bool = False

    def __post_init__(self) -> None:
        if self.n_poses < 1 or self.robots < 1 or self.samples < 1:
            raise ValueError("n_poses, robots and samples must be >= 1")
        if self.pool_size <= self.n_poses:
            raise ValueError(f"pool_size ({self.pool_size}) must exceed n_poses ({self.n_poses})")
        if not (self.sigma_force >= 0 and self.sigma_torque >= 0):
            raise ValueError("noise sigmas must be >= 0")
        if any(not (level >= 0 and math.isfinite(level)) for level in self.sensor_matrix_levels):
            raise ValueError("sensor_matrix_levels must be finite and >= 0")
        unknown = [name for name in self.task_indices if name not in TASK_INDEX_NAMES]
        if unknown or len(set(self.task_indices)) != len(self.task_indices):
            raise ValueError(f"task_indices must be distinct names of {TASK_INDEX_NAMES}; got {self.task_indices}")

    @property
    def sigma(self) -> Array:
        """Noise per axis of one sample ``[Fx … Tz]``, N and N·m."""
        return np.repeat([self.sigma_force, self.sigma_torque], 3)

    def recording_model(self) -> RecordingModel:
        """The :class:`~wrenchcal.simulate.RecordingModel` of one calibration recording (no drift)."""
        return RecordingModel(
            samples=self.samples,
            sigma=tuple(float(s) for s in self.sigma),
            drift_force=0.0,
            drift_torque=0.0,
            spike_fraction=self.spike_fraction,
            pulled_configurations=self.pulled_configurations,
        )


#: The ``--quick`` study: a 4,000-configuration pool and 5 robots.
ARM_QUICK = ArmStudySettings(pool_size=4000, robots=5, quick=True)


# -- stage 2: identifiability ---------------------------------------------------------
@dataclass(frozen=True)
class Analysis:
    """The augmented model's identifiability over Ω.

    Attributes
    ----------
    names : tuple of str
        Names of ``x = (p, b)``.
    identifiability : IdentifiabilityResult
    free : ndarray of int
        Identifiable entries of ``x``.
    blocks : ScaledBlocks
        Scaled Jacobian blocks of Ω on ``free`` (for DETMAX).
    reasons : dict of str to str
        Physical reason of every eliminated parameter.
    """

    names: tuple[str, ...]
    identifiability: IdentifiabilityResult
    free: NDArray[np.intp]
    blocks: ScaledBlocks
    reasons: dict[str, str]


def augmented_jacobian(robot: GravityRobot, q: Array, p: Array, chunk: int = 10000) -> Array:
    """``∂(wrench + b)/∂(p, b)`` over ``q`` (N, n_joints), shape ``(N, 6, P + 6)``."""
    n_params = len(robot.params)
    out = np.empty((q.shape[0], 6, n_params + 6))
    for start in range(0, q.shape[0], chunk):
        out[start : start + chunk, :, :n_params] = robot.wrench_jacobians(q[start : start + chunk], p)[1]
    out[:, :, n_params:] = np.eye(6)
    return out


def explain(robot: GravityRobot, q: Array, ident: IdentifiabilityResult, names: tuple[str, ...], count: int = 500) -> dict[str, str]:
    """A physical reason for every eliminated parameter (:func:`wrenchcal.explain.explain_eliminated`), on ``count`` configurations of ``q``."""
    from wrenchcal.explain import explain_eliminated

    reasons = explain_eliminated(robot, q, ident, names, configurations=count)
    return {e.name: reasons.get(e.name, e.reason) for e in ident.eliminated}


def analyse(robot: GravityRobot, whole: ConfigurationPool) -> Analysis:
    """Identifiable set of ``(p, b)`` over Ω at nominal, its scaled blocks and the reasons."""
    names = robot.params.names + BIAS_NAMES
    jac = augmented_jacobian(robot, whole.q, robot.params.nominal)
    ident = robot_identifiability(robot, jac.reshape(-1, jac.shape[2]), names)
    free = np.asarray(ident.identifiable, dtype=np.intp)
    blocks = scaled_blocks(jac, free)
    return Analysis(names, ident, free, blocks, explain(robot, whole.q, ident, names))


# -- stage 4: simulated robots ---------------------------------------------------------
def perturbed_indices(robot: GravityRobot) -> NDArray[np.intp]:
    """Parameters with factory tolerances: every kinematic one, the mounting and the sensor rotation."""
    index = robot.params.index
    core = [index[name] for name in MOUNTING_ROTATION + SENSOR_ROTATION]
    return np.array(list(range(robot.n_kinematic)) + core, dtype=np.intp)


def draw_robot(robot: GravityRobot, tolerances: Tolerances, rng: np.random.Generator) -> tuple[Array, Array]:
    """A simulated arm ``p_actual`` (P,) and its sensor bias (6,), SI (see :class:`Tolerances`)."""
    spec = robot.params
    p = np.array(spec.nominal, dtype=float)
    which = perturbed_indices(robot)
    sigma = np.array([tolerances.length_sigma if spec.kinds[j] == "length" else tolerances.angle_sigma for j in which])
    p[which] += rng.standard_normal(which.size) * sigma
    m = spec.index[MASS]
    p[m] *= 1.0 + rng.uniform(-1.0, 1.0) * tolerances.mass_relative
    cog = [spec.index[name] for name in CENTRE_OF_GRAVITY]
    p[cog] += rng.uniform(-1.0, 1.0, 3) * tolerances.cog_half_width
    bias = rng.uniform(-1.0, 1.0, 6) * np.repeat([tolerances.bias_force, tolerances.bias_torque], 3)
    return p, bias


def sensor_matrix_error(epsilon: float, unit_draw: Array, scale: Array) -> Array:
    """The error ``E`` (6, 6) of a sensor calibration matrix of relative size ``epsilon``.

    ``E_ij = ε Z_ij s_i / s_j`` with ``Z`` standard normal (``unit_draw``) and ``s``
    (6,) the typical size of each axis (the tool's weight for forces, weight × lever
    arm for torques), so that every entry changes a reading by about ε of a
    full-size signal whatever the units; the sensor reads ``(I + E) w``.
    """
    return epsilon * unit_draw * np.outer(scale, 1.0 / scale)


@dataclass(frozen=True)
class RobotCalibration:
    """One simulated recording of one robot and its calibration.

    Attributes
    ----------
    p_actual, bias_actual : ndarray
        The simulated robot and its bias.
    data : PreparedData
    outcome : CalibrationOutcome
    seconds : float
        Wall time of prepare + calibrate (not written to files).
    """

    p_actual: Array
    bias_actual: Array
    data: PreparedData
    outcome: CalibrationOutcome
    seconds: float


def calibrate_robot(
    robot: GravityRobot,
    q_cal: Array,
    free: NDArray[np.intp],
    p_actual: Array,
    bias: Array,
    model: RecordingModel,
    rng: np.random.Generator,
    sensor_matrix: Array | None = None,
) -> RobotCalibration:
    """Record the robot at ``q_cal`` (n, n_joints), optionally through ``I + sensor_matrix``, and calibrate it."""
    ids = tuple(f"pose{k + 1:03d}" for k in range(q_cal.shape[0]))
    sim = simulate_recording(robot, q_cal, ids, free, model, rng, actual=(p_actual, bias))
    recording = sim.recording
    if sensor_matrix is not None:
        recording = replace(recording, wrench=recording.wrench @ (np.eye(6) + sensor_matrix).T)
    start = time.perf_counter()
    data = prepare(recording, robot)
    outcome = calibrate(robot, data, free=free)
    return RobotCalibration(p_actual, bias, data, outcome, time.perf_counter() - start)


def floor_parameters(robot: GravityRobot, q_cal: Array, free: NDArray[np.intp], p_actual: Array) -> Array:
    """The limit of calibration: the model a noise-free, bias-free recording at ``q_cal`` calibrates to, (P,).

    The start is the actual robot with every eliminated parameter at its nominal
    value; a Gauss–Newton fit of the identifiable set to the actual robot's exact
    wrench then moves the identifiable parameters onto the combination the
    wrench sees (where two parameters are tied, e.g. the offsets of parallel
    joints, the kept one carries their sum). The residual is zero to round-off:
    this model predicts every wrench of the actual robot exactly, and its
    position and orientation errors are what no gravity calibration can remove.
    """
    n_params = len(robot.params)
    start = np.concatenate([robot.params.nominal, np.zeros(6)])
    start[free] = np.concatenate([p_actual, np.zeros(6)])[free]
    measured = robot.forward(q_cal, p_actual).wrench.reshape(-1)

    def predict(x: Array) -> Prediction:
        result = robot.jacobians(q_cal, x[:n_params])
        jac = np.concatenate([result.d_wrench, np.broadcast_to(np.eye(6), (q_cal.shape[0], 6, 6))], axis=2).reshape(-1, n_params + 6)
        return Prediction((result.forward.wrench + x[n_params:]).reshape(-1), jac, True)

    return identify(predict, measured, start, free).p[:n_params]


# -- stage 5: errors ---------------------------------------------------------------------
def swing_angle(rotation: Array, axis: Array) -> Array:
    """Angle of each rotation (N, 3, 3) with its twist about the unit ``axis`` (3,) removed, rad.

    Swing–twist: ``q = q_swing ⊗ q_twist`` with ``q_twist`` a rotation about
    ``axis`` and ``q_swing`` about an axis perpendicular to it. For
    ``q = (w, v)``, ``|q_twist|`` before normalisation is ``√(w² + (v·a)²) =
    cos(θ_swing/2)``, so ``θ_swing = 2 atan2(‖v − (v·a) a‖, √(w² + (v·a)²))``.
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    quat = quaternion_from_rotation(rotation)
    w, v = quat[:, 0], quat[:, 1:]
    along = v @ a
    across = np.linalg.norm(v - along[:, None] * a, axis=1)  # not √(|v|² − (v·a)²): no cancellation
    return 2.0 * np.arctan2(across, np.sqrt(w**2 + along**2))


def predicted_orientation_rms(robot: GravityRobot, q: Array, p: Array, free: NDArray[np.intp], covariance: Array) -> Array:
    """First-order RMS orientation error at each configuration, ``sqrt(trace(J_ω Σ J_ωᵀ))``, rad, (N,)."""
    jw = tool_angular_jacobian(robot, q, p)[:, :, free]
    return np.sqrt(np.sum((jw @ covariance) * jw, axis=(1, 2)))


@dataclass(frozen=True)
class PoseErrors:
    """Errors of one model against the actual robot on Ω_t.

    Attributes
    ----------
    orientation : ndarray, shape (N,)
        ``∠(R_model R_actualᵀ)``, rad.
    orientation_no_heading : ndarray, shape (N,)
        The same with the twist about the vertical removed, rad.
    position : ndarray, shape (N,)
        ``‖t_model − t_actual‖``, m.
    """

    orientation: Array
    orientation_no_heading: Array
    position: Array


def pose_errors(model_rotation: Array, model_position: Array, actual_rotation: Array, actual_position: Array, up: Array) -> PoseErrors:
    """Orientation, heading-free orientation and position errors of a model (see :class:`PoseErrors`)."""
    relative = model_rotation @ np.swapaxes(actual_rotation, 1, 2)
    return PoseErrors(rotation_angle(relative), swing_angle(relative, up), np.linalg.norm(model_position - actual_position, axis=1))


def _forward_pose_errors(model: ForwardResult, actual: ForwardResult, up: Array) -> PoseErrors:
    """:func:`pose_errors` of two forward results (robots on the gravity core report the orientation)."""
    if model.rotation is None or actual.rotation is None:
        raise TypeError("pose errors need forward results with the tool orientation")
    return pose_errors(model.rotation, model.position, actual.rotation, actual.position, up)


@dataclass(frozen=True)
class RobotResult:
    """Everything kept of one Monte Carlo robot.

    Attributes
    ----------
    calibration : RobotCalibration
    p_floor : ndarray, shape (P,)
        The limit of calibration (:func:`floor_parameters`).
    before, after, floor : PoseErrors
        Nominal, calibrated and floor models against the actual robot.
    correctable : PoseErrors
        The nominal model against the floor model: the part of the error before
        that a perfect calibration removes.
    estimation : PoseErrors
        The calibrated model against the floor model: the part the noise leaves.
    predicted : dict of str to ndarray, shape (N,)
        First-order RMS errors per configuration of Ω_t: ``position_estimator``,
        ``position_crb`` (m), ``orientation_estimator``, ``orientation_crb`` (rad).
    crb_covariance : ndarray, shape (k, k)
        Cramér–Rao bound of the identified entries with the known noise, SI.
    """

    calibration: RobotCalibration
    p_floor: Array
    before: PoseErrors
    after: PoseErrors
    floor: PoseErrors
    correctable: PoseErrors
    estimation: PoseErrors
    predicted: dict[str, Array]
    crb_covariance: Array


def crb_covariance(robot: GravityRobot, q_cal: Array, p: Array, free: NDArray[np.intp], sigma: Array, samples: int) -> Array:
    """Cramér–Rao bound of the identified entries of ``(p, b)``: ``(Jᵀ W J)⁻¹``, ``W = samples/σ²`` per axis."""
    jac = augmented_jacobian(robot, q_cal, p)[:, :, free].reshape(-1, len(free))
    weight = np.tile(samples / np.asarray(sigma) ** 2, q_cal.shape[0])
    return cast(Array, np.linalg.inv(jac.T @ (jac * weight[:, None])))  # numpy's stubs widen inv's float64 to floating


def evaluate_robot(
    robot: GravityRobot, target: ConfigurationPool, q_cal: Array, free: NDArray[np.intp], cal: RobotCalibration, settings: ArmStudySettings
) -> RobotResult:
    """Stage 5 for one robot: errors before, after and at the floor on Ω_t, and the predicted errors."""
    n_params = len(robot.params)
    nominal = robot.params.nominal
    p_floor = floor_parameters(robot, q_cal, free, cal.p_actual)
    actual = robot.forward(target.q, cal.p_actual)
    up = -robot.core.frames(cal.p_actual).gravity_base
    models = {name: robot.forward(target.q, p) for name, p in (("before", nominal), ("after", cal.outcome.p), ("floor", p_floor))}
    errs = {name: _forward_pose_errors(f, actual, up) for name, f in models.items()}
    correctable = _forward_pose_errors(models["before"], models["floor"], up)
    estimation = _forward_pose_errors(models["after"], models["floor"], up)
    kinematic = cal.outcome.free < n_params
    free_p = cal.outcome.free[kinematic]
    est = cal.outcome.covariance[np.ix_(kinematic, kinematic)]
    crb_full = crb_covariance(robot, q_cal, cal.p_actual, free, settings.sigma, settings.samples) if np.all(settings.sigma > 0) else np.zeros((len(free), len(free)))
    crb = crb_full[np.ix_(kinematic, kinematic)]
    position = predicted_position_rms(robot, target.q, cal.outcome.p, free_p, {"estimator": est, "crb": crb})
    assert isinstance(position, dict)
    predicted = {
        "position_estimator": position["estimator"],
        "position_crb": position["crb"],
        "orientation_estimator": predicted_orientation_rms(robot, target.q, cal.outcome.p, free_p, est),
        "orientation_crb": predicted_orientation_rms(robot, target.q, cal.outcome.p, free_p, crb),
    }
    return RobotResult(cal, p_floor, errs["before"], errs["after"], errs["floor"], correctable, estimation, predicted, crb_full)


# -- stage 7: task indices -----------------------------------------------------------------
@dataclass(frozen=True)
class ArmSelection:
    """One index's DETMAX selection in the arm study.

    Attributes
    ----------
    index : str
    chosen : ndarray of int, shape (n,)
        Rows of Ω.
    history : ndarray
        The index after every excursion (I and I_orient: ``sqrt(phi)``, non-increasing).
    final_indices : dict of str to float
        O1–O5 of the chosen design.
    predicted : dict of str to float
        Predicted RMS over Ω_t after calibrating from these poses, at nominal
        parameters, from the Cramér–Rao bound at the study's noise:
        ``orientation`` (rad) and ``position`` (m).
    """

    index: str
    chosen: NDArray[np.intp]
    history: Array
    final_indices: dict[str, float]
    predicted: dict[str, float]


def predicted_from_poses(robot: GravityRobot, q_cal: Array, target_q: Array, free: NDArray[np.intp], settings: ArmStudySettings) -> dict[str, float]:
    """Predicted RMS TCP orientation (rad) and position (m) error over ``target_q`` after calibrating at ``q_cal``.

    First order at nominal: the Cramér–Rao bound of ``(p, b)`` (:func:`crb_covariance`,
    ``settings.samples`` samples of ``settings.sigma`` per pose), its kinematic block
    mapped by the tool's angular and position Jacobians, aggregated as
    ``sqrt(mean(pred²))`` over the targets. Zeros without noise.
    """
    if not np.all(settings.sigma > 0):
        return {"orientation": 0.0, "position": 0.0}
    nominal = robot.params.nominal
    kinematic = free < len(robot.params)
    crb = crb_covariance(robot, q_cal, nominal, free, settings.sigma, settings.samples)[np.ix_(kinematic, kinematic)]
    orientation = predicted_orientation_rms(robot, target_q, nominal, free[kinematic], crb)
    position = predicted_position_rms(robot, target_q, nominal, free[kinematic], {"crb": crb})
    assert isinstance(position, dict)
    return {"orientation": float(np.sqrt(np.mean(orientation**2))), "position": float(np.sqrt(np.mean(position["crb"] ** 2)))}


@dataclass(frozen=True)
class IndexRun:
    """One Monte Carlo robot calibrated from one index's poses: RMS errors over Ω_t after calibration.

    Attributes
    ----------
    orientation : float
        RMS TCP orientation error, rad.
    position : float
        RMS TCP position error, m.
    converged : bool
    """

    orientation: float
    position: float
    converged: bool

    @staticmethod
    def of(errors: PoseErrors, converged: bool) -> "IndexRun":
        return IndexRun(float(np.sqrt(np.mean(errors.orientation**2))), float(np.sqrt(np.mean(errors.position**2))), bool(converged))


# -- stage 6: sensor calibration matrix ----------------------------------------------------
@dataclass(frozen=True)
class SensorMatrixRun:
    """One robot recorded through ``I + E`` of relative size ``epsilon`` and calibrated."""

    epsilon: float
    matrix: Array
    result: RobotResult


# -- the whole study ---------------------------------------------------------------------
@dataclass
class ArmStudy:
    """Everything the arm study computed; :mod:`wrenchcal.report.arm_report` writes it."""

    settings: ArmStudySettings
    robot: GravityRobot
    whole: ConfigurationPool
    target: ConfigurationPool
    analysis: Analysis
    chosen: NDArray[np.intp]
    selection_history: Array
    selection_indices: dict[str, float]
    robots: list[RobotResult]
    sensor_matrix: list[SensorMatrixRun]
    times: StageTimes
    selections: dict[str, ArmSelection] = field(default_factory=dict)
    """Every index's selection, O1 first, then ``settings.task_indices``."""
    by_index: dict[str, list[IndexRun]] = field(default_factory=dict)
    """Per index, one :class:`IndexRun` per Monte Carlo robot (the same robots and draws)."""
    task_target_q: Array | None = None
    """The task indices' target configurations (T, n_joints), SI; None without task indices."""
    task_target_source: str = "omega_t"
    """``"omega_t"`` (the study's Ω_t) or the name of the ``--target`` file."""


STREAMS: tuple[str, ...] = ("pools", "selection", "robots", "recordings", "sensor_matrix")


def streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """Independent seed sequences per purpose (:data:`STREAMS`)."""
    return dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS))))


@dataclass(frozen=True)
class ArmMonteCarloContext:
    """What every Monte Carlo robot of the arm study shares (:func:`arm_monte_carlo_robot`; sent once to each worker)."""

    robot: GravityRobot
    target: ConfigurationPool
    q_cal: Array
    free: NDArray[np.intp]
    settings: ArmStudySettings
    task_q: dict[str, Array] = field(default_factory=dict)
    """Each task index's calibration poses (n, n_joints)."""


def arm_monte_carlo_robot(
    context: ArmMonteCarloContext, seeds: tuple[np.random.SeedSequence, np.random.SeedSequence]
) -> tuple[RobotResult, dict[str, IndexRun]]:
    """Stages 4–5 for one robot, drawn from the first seed, recorded with the second, calibrated and evaluated; stage 7's calibrations of it.

    Every task index's recording of the robot starts the recording stream anew from
    the second seed: the same noise draws, at that index's poses (paired).
    """
    robot, settings = context.robot, context.settings
    p_actual, bias = draw_robot(robot, settings.tolerances, np.random.default_rng(seeds[0]))
    model = settings.recording_model()
    cal = calibrate_robot(robot, context.q_cal, context.free, p_actual, bias, model, np.random.default_rng(seeds[1]))
    result = evaluate_robot(robot, context.target, context.q_cal, context.free, cal, settings)
    runs = {"O1": IndexRun.of(result.after, cal.outcome.result.success)}
    if context.task_q:
        actual = robot.forward(context.target.q, p_actual)
        up = -robot.core.frames(p_actual).gravity_base
        for name, q_task in context.task_q.items():
            task_cal = calibrate_robot(robot, q_task, context.free, p_actual, bias, model, np.random.default_rng(seeds[1]))
            after = _forward_pose_errors(robot.forward(context.target.q, task_cal.outcome.p), actual, up)
            runs[name] = IndexRun.of(after, task_cal.outcome.result.success)
    return result, runs


def run_arm_study(
    robot: GravityRobot,
    settings: ArmStudySettings,
    on_stage: Callable[[str], None] | None = None,
    on_progress: Callable[[str, int, int, str], None] | None = None,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    task_target_q: Array | None = None,
    task_target_source: str = "omega_t",
) -> ArmStudy:
    """Run the study (see the module docstring).

    ``task_target_q`` (T, n_joints), SI, are the task indices' target
    configurations (default: Ω_t; ``task_target_source`` names them); the
    errors are reported on Ω_t.

    ``on_stage(name)`` is called at the start of each stage; ``on_progress(label,
    done, total, note)`` during the long ones. The Monte Carlo robots run through
    :func:`wrenchcal.executor.map_tasks` on ``workers`` processes or a Dask
    ``scheduler``; every robot has its own seeds, so the results do not depend on it.
    """
    if not isinstance(robot, GravityRobot) or robot.core.layout.world_frame or robot.core.layout.tool_frame:
        raise ValueError("the arm study needs a serial arm (orientations in the base frame, fixed tool centre point)")
    times = StageTimes()
    seeds = streams(settings.seed)

    def stage(name: str) -> None:
        times.start(name)
        if on_stage is not None:
            on_stage(name)

    stage("pools")
    whole, target = make_pools(robot, settings.pool_size, np.random.default_rng(seeds["pools"]))

    stage("identifiability")
    analysis = analyse(robot, whole)
    free = analysis.free

    stage("selection O1")
    detmax_progress = None if on_progress is None else (lambda it, value: on_progress("DETMAX O1", it, 0, f"O1 = {value:.6g}"))
    selection = select_configurations(analysis.blocks.blocks, settings.n_poses, index="O1", rng=np.random.default_rng(seeds["selection"]), progress=detmax_progress)
    chosen = np.asarray(selection.indices, dtype=np.intp)
    q_cal = whole.q[chosen]
    selections = {"O1": ArmSelection("O1", chosen, np.asarray(selection.history, dtype=float), selection.observability.as_dict(), predicted_from_poses(robot, q_cal, target.q, free, settings))}
    targets = target.q if task_target_q is None else np.asarray(task_target_q, dtype=float)
    sigma_mean = settings.sigma / np.sqrt(settings.samples)
    # the task indices on the rows the Cramér–Rao bound weighs (without noise: the paper's rows)
    task_blocks = noise_weighted_blocks(analysis.blocks, sigma_mean) if settings.task_indices and np.all(sigma_mean > 0) else analysis.blocks
    for name in settings.task_indices:
        from wrenchcal.plan import task_weight

        stage(f"selection {name}")
        weight = task_weight(robot, name, targets, task_blocks)
        task_progress = None if on_progress is None else (lambda it, value, n=name: on_progress(f"DETMAX {n}", it, 0, f"{n} = {value:.6g}"))
        task = select_configurations(task_blocks.blocks, settings.n_poses, index=name, rng=np.random.default_rng(seeds["selection"]), progress=task_progress, target=weight)
        rows = np.asarray(task.indices, dtype=np.intp)
        # O1–O5 of every design on the paper's rows
        observability = indices_of_jacobian(analysis.blocks.blocks[rows].reshape(-1, analysis.blocks.blocks.shape[2]), len(rows))
        selections[name] = ArmSelection(name, rows, np.asarray(task.history, dtype=float), observability.as_dict(), predicted_from_poses(robot, whole.q[rows], target.q, free, settings))

    stage("monte carlo")
    model = settings.recording_model()
    robot_seeds = seeds["robots"].spawn(settings.robots)
    recording_seeds = seeds["recordings"].spawn(settings.robots)
    finished = [0]

    def on_done(position: int) -> None:
        finished[0] += 1
        if on_progress is not None:
            on_progress("Monte Carlo", finished[0], settings.robots, "")

    task_q = {name: whole.q[sel.chosen] for name, sel in selections.items() if name != "O1"}
    context = ArmMonteCarloContext(robot, target, q_cal, free, settings, task_q)
    outcomes = map_tasks(arm_monte_carlo_robot, list(zip(robot_seeds, recording_seeds)), workers, scheduler, shared=context, on_done=on_done)
    results = [result for result, _ in outcomes]
    by_index = {name: [runs[name] for _, runs in outcomes] for name in selections}

    stage("sensor calibration matrix")
    first = results[0].calibration
    nominal_weight = robot.params.nominal[robot.params.index[MASS]] * 9.81
    lever = max(float(np.linalg.norm(cog_in_sensor_frame(robot, robot.params.nominal))), 1e-3)
    scale = np.repeat([nominal_weight, nominal_weight * lever], 3)
    unit = np.random.default_rng(seeds["sensor_matrix"]).standard_normal((6, 6))
    runs = []
    for epsilon in settings.sensor_matrix_levels:
        matrix = sensor_matrix_error(epsilon, unit, scale)
        # the same noise as robot 1's own recording (common random numbers): the levels differ by E only
        cal = calibrate_robot(robot, q_cal, free, first.p_actual, first.bias_actual, model, np.random.default_rng(recording_seeds[0]), matrix)
        runs.append(SensorMatrixRun(float(epsilon), matrix, evaluate_robot(robot, target, q_cal, free, cal, settings)))
    times.stop()
    return ArmStudy(
        settings, robot, whole, target, analysis, chosen, np.asarray(selection.history, dtype=float), selection.observability.as_dict(), results, runs, times,
        selections, by_index, targets if settings.task_indices else None, task_target_source if settings.task_indices else "omega_t",
    )

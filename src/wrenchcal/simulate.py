"""Simulated robots and simulated F/T measurements (paper §5).

* Actual parameters: nominal plus independent uniform errors of ``±length_error``
  (default 2 mm) on lengths and ``±angle_error`` (default 1°) on angles (paper §5),
  and ``±mass_error`` (default 0: Table 1 keeps ``m`` at nominal) on the mass. By
  default only the identifiable parameters get errors, as the paper's Table 1
  does; ``which="all"`` perturbs every parameter, the honest case in which part of
  the error cannot be seen by the wrench and stays after calibration.
* Measurements: the actual gravity wrench plus zero-mean normal noise, drawn
  independently per axis and per sample. The paper's "±1 N and ±0.2 N·m" are read
  as ``bound_sigmas``-sigma bounds (default 3: σ_F = 1/3 N, σ_T = 0.2/3 N·m);
  ``samples`` readings per configuration (default 100).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from wrenchcal.recording import Recording
from wrenchcal.robots.base import GravityRobot, Robot

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ParameterErrorModel:
    """Uniform errors that turn nominal parameters into a simulated actual robot.

    Attributes
    ----------
    length_error : float
        Half-width of the uniform error on lengths, m (paper: 2 mm).
    angle_error : float
        Half-width on angles, rad (paper: 1°).
    mass_error : float
        Half-width on the mass, kg (paper: 0).
    which : {"identifiable", "all"}
        Perturb only the identifiable parameters (paper), or every parameter.
    """

    length_error: float = 2e-3
    angle_error: float = math.radians(1.0)
    mass_error: float = 0.0
    which: Literal["identifiable", "all"] = "identifiable"

    def half_widths(self, kinds: tuple[str, ...]) -> Array:
        """Half-width of the error of each parameter, SI, shape ``(P,)``."""
        table = {"length": self.length_error, "angle": self.angle_error, "mass": self.mass_error}
        return np.array([table[kind] for kind in kinds])


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise of the simulated F/T readings.

    Attributes
    ----------
    force_bound : float
        The paper's force error bound, N (±1 N).
    torque_bound : float
        The paper's torque error bound, N·m (±0.2 N·m).
    bound_sigmas : float
        How many standard deviations the bounds are (default 3).
    samples : int
        Readings per calibration configuration (paper: 100).
    """

    force_bound: float = 1.0
    torque_bound: float = 0.2
    bound_sigmas: float = 3.0
    samples: int = 100

    def __post_init__(self) -> None:
        if not (self.force_bound >= 0 and self.torque_bound >= 0 and self.bound_sigmas > 0):
            raise ValueError("noise bounds must be >= 0 and bound_sigmas > 0")
        if self.samples < 1:
            raise ValueError(f"samples must be >= 1, got {self.samples}")

    @property
    def sigma(self) -> Array:
        """Standard deviation per wrench axis ``[Fx, Fy, Fz, Tx, Ty, Tz]``, N and N·m."""
        return np.repeat([self.force_bound, self.torque_bound], 3) / self.bound_sigmas

    def scaled(self, force_bound: float) -> "NoiseModel":
        """The same model with the force bound changed and the torque bound in proportion (Table 6)."""
        ratio = force_bound / self.force_bound if self.force_bound > 0 else 0.0
        return NoiseModel(force_bound, self.torque_bound * ratio, self.bound_sigmas, self.samples)


def actual_parameters(
    nominal: Array, kinds: tuple[str, ...], identifiable: NDArray[np.intp], errors: ParameterErrorModel, rng: np.random.Generator
) -> Array:
    """A simulated actual robot: nominal + uniform errors, shape ``(P,)``.

    Parameters
    ----------
    nominal : ndarray, shape (P,)
    kinds : tuple of str
        Kind of each parameter ("length", "angle", "mass").
    identifiable : ndarray of int
        Indices of the identifiable parameters.
    errors : ParameterErrorModel
    rng : numpy.random.Generator
    """
    half = errors.half_widths(kinds)
    draw = rng.uniform(-1.0, 1.0, size=nominal.shape) * half
    if errors.which == "identifiable":
        mask = np.zeros(nominal.shape, dtype=bool)
        mask[identifiable] = True
        draw = np.where(mask, draw, 0.0)
    elif errors.which != "all":
        raise ValueError(f"errors.which must be 'identifiable' or 'all', got {errors.which!r}")
    return nominal + draw


def tolerance_parameters(robot: Robot, cog_error: float, mass_error: float, rng: np.random.Generator) -> Array:
    """A simulated actual robot drawn from its tolerances, shape ``(P,)``.

    Every kinematic, mounting and sensor parameter is its nominal value plus a
    normal error with the tolerance as σ (:meth:`wrenchcal.priors.Tolerances.sigma`:
    the prior ``calibrate`` assumes); the tool's centre of gravity gets a
    uniform error within ``±cog_error`` (m) per coordinate and its mass within
    ``±mass_error`` (kg), not the wide prior of a tool nobody has weighed.
    """
    from wrenchcal.robots.core import CENTRE_OF_GRAVITY, MASS

    spec = robot.params
    sigma = robot.tolerances.sigma(spec)[: len(spec)]
    draw = rng.standard_normal(len(spec)) * sigma
    for name in CENTRE_OF_GRAVITY:
        draw[spec.index[name]] = rng.uniform(-1.0, 1.0) * cog_error
    draw[spec.index[MASS]] = rng.uniform(-1.0, 1.0) * mass_error
    return spec.nominal + draw


@dataclass(frozen=True)
class Measurements:
    """Simulated F/T readings at calibration configurations.

    Attributes
    ----------
    samples : ndarray, shape (n, S, 6)
        Every reading, N and N·m.
    mean : ndarray, shape (n, 6)
        Mean over the S readings of each configuration.
    true : ndarray, shape (n, 6)
        The noise-free wrench of the actual robot.
    sigma : ndarray, shape (6,)
        Noise standard deviation per axis of one reading.
    """

    samples: Array
    mean: Array
    true: Array
    sigma: Array

    @property
    def unit_noise(self) -> Array:
        """The noise in units of σ per axis, shape (n, S, 6) (zero where σ = 0): reusable as ``standard_normal``."""
        return (self.samples - self.true[:, None, :]) / np.where(self.sigma > 0, self.sigma, 1.0)


def measure(
    robot: Robot, q: Array, p_actual: Array, noise: NoiseModel, rng: np.random.Generator, standard_normal: Array | None = None
) -> Measurements:
    """Simulate ``noise.samples`` readings per configuration of ``q`` (n, n_joints).

    Parameters
    ----------
    standard_normal : ndarray, shape (n, samples, 6), optional
        Unit normal draws to scale by σ instead of drawing from ``rng`` (common
        random numbers: the same noise pattern at several noise levels).

    Raises
    ------
    ValueError
        If a configuration is not assembled for the actual robot.
    """
    true = robot.forward(q, p_actual)
    if not np.all(true.assembled):
        raise ValueError(f"{int(np.count_nonzero(~true.assembled))} configuration(s) cannot be assembled by the actual robot")
    sigma = noise.sigma
    shape = (q.shape[0], noise.samples, 6)
    if standard_normal is None:
        standard_normal = rng.standard_normal(shape)
    elif standard_normal.shape != shape:
        raise ValueError(f"standard_normal must have shape {shape}, got {standard_normal.shape}")
    samples = true.wrench[:, None, :] + standard_normal * sigma
    return Measurements(samples, samples.mean(axis=1), true.wrench, sigma)


@dataclass(frozen=True)
class RecordingModel:
    """A simulated F/T recording along a calibration plan (``wrenchcal simulate-recording``).

    Defaults (wrenchcal's choices): the noise per axis is the ATI Mini40 accuracy
    quoted in the paper (±0.25, ±0.2, ±0.45 N; ±0.0125, ±0.0125, ±0.02 N·m) read as
    3σ; the bias is uniform within ±``bias_force`` N / ±``bias_torque`` N·m per axis;
    the bias drifts linearly in time; a few samples are spikes (a touch), and a few
    configurations carry a constant offset on all their samples (a cable pulling).

    Attributes
    ----------
    samples : int
        Samples per configuration.
    rate : float
        Sample rate, Hz.
    settle : float
        Wait after each move before sampling, s.
    sigma : tuple of 6 float
        Noise standard deviation per axis, N and N·m.
    bias_force, bias_torque : float
        Half-widths of the uniform bias, N and N·m.
    drift_force, drift_torque : float
        Largest bias drift rate per axis, N/s and N·m/s (each axis draws its rate
        uniformly within ±).
    spike_fraction : float
        Share of samples replaced by a spike.
    spike_force, spike_torque : float
        Spike size, N and N·m (random sign and axis).
    pulled_configurations : int
        Configurations whose samples all carry a constant offset.
    pull_force : float
        Size of that offset, N (on a random force axis).
    mass_error : float
        Half-width of the tool-mass error, kg.
    errors : ParameterErrorModel
        Errors of the actual robot on the identified parameters.
    from_tolerances : bool
        Draw the actual robot from the robot's tolerances instead
        (:func:`tolerance_parameters`: every parameter, the calibration's prior);
        ``errors`` then sets only the tool's centre of gravity (``length_error``).
    """

    samples: int = 50
    rate: float = 100.0
    settle: float = 0.5
    sigma: tuple[float, ...] = (0.25 / 3, 0.2 / 3, 0.45 / 3, 0.0125 / 3, 0.0125 / 3, 0.02 / 3)
    bias_force: float = 1.0
    bias_torque: float = 0.05
    drift_force: float = 2e-5
    drift_torque: float = 1e-6
    spike_fraction: float = 0.002
    spike_force: float = 8.0
    spike_torque: float = 0.4
    pulled_configurations: int = 2
    pull_force: float = 1.5
    mass_error: float = 0.01
    errors: ParameterErrorModel = ParameterErrorModel()
    from_tolerances: bool = False

    def __post_init__(self) -> None:
        if self.samples < 1 or self.rate <= 0 or self.settle < 0:
            raise ValueError("samples must be >= 1, rate > 0 and settle >= 0")
        if len(self.sigma) != 6 or min(self.sigma) < 0:
            raise ValueError("sigma must hold 6 non-negative values")
        if not 0 <= self.spike_fraction < 1 or self.pulled_configurations < 0:
            raise ValueError("spike_fraction must be in [0, 1) and pulled_configurations >= 0")


@dataclass(frozen=True)
class SimulatedRecording:
    """A simulated recording and the truth behind it.

    Attributes
    ----------
    recording : Recording
        The samples, in the recorded-data format.
    p_actual : ndarray, shape (P,)
        The simulated robot's parameters, SI.
    bias : ndarray, shape (6,)
        Sensor bias at ``t = 0``, N and N·m.
    drift : ndarray, shape (6,)
        Bias drift rate, N/s and N·m/s.
    spikes : ndarray of bool, shape (M,)
        Samples that are spikes.
    pulled : ndarray of int
        Indices of the configurations with a constant offset.
    """

    recording: Recording
    p_actual: Array
    bias: Array
    drift: Array
    spikes: NDArray[np.bool_]
    pulled: NDArray[np.intp]

    @property
    def mean_bias(self) -> Array:
        """Sensor bias ``(6,)`` at the recording's mean time (what a calibration of it identifies), N and N·m."""
        t = self.recording.t
        return self.bias + self.drift * (float(np.mean(t)) if t is not None else 0.0)

    def truth_document(self, robot: Robot, description: str = "") -> dict[str, object]:
        """The simulated robot as a parameter file (``simulate-recording --truth-out``; ``--actual`` reads it back).

        Its ``sensor_bias`` is :attr:`mean_bias`; ``calibration`` holds the bias at
        the start and its drift, the number of spike samples and the pulled
        configurations (by id).
        """
        from wrenchcal.io import parameter_document
        from wrenchcal.robots.base import WRENCH_COLUMNS

        ids = self.recording.config_ids
        extra = {
            "sensor_bias": {c: float(v) for c, v in zip(WRENCH_COLUMNS, self.mean_bias)},
            "calibration": {
                "bias_at_start": [float(v) for v in self.bias],
                "bias_drift_per_s": [float(v) for v in self.drift],
                "spike_samples": int(self.spikes.sum()),
                "pulled_configurations": [ids[k] for k in self.pulled],
            },
        }
        return parameter_document(robot.params, robot.name, self.p_actual, description=description, extra=extra)


def simulate_plan(
    robot: Robot,
    q: Array,
    config_ids: tuple[str, ...] | None = None,
    *,
    samples: int = 50,
    seed: int = 0,
    actual: tuple[Array, Array] | None = None,
) -> SimulatedRecording:
    """A realistic recording of a plan by a simulated robot (``wrenchcal simulate-recording``).

    The simulated robot is drawn from the robot's tolerances
    (:func:`tolerance_parameters`: every parameter, seen by gravity or not; the
    tool's CoG within ±2 mm, its mass within ±10 g), a slowly drifting sensor bias,
    per-sample noise, a few spikes and a few configurations offset by a constant
    pull (:class:`RecordingModel`); the time between configurations is the move
    time of the slowest joint.

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (n, n_joints)
        The configurations, in visiting order, SI (a :class:`~wrenchcal.plan.PlanResult`'s ``q``).
    config_ids : tuple of str, length n, optional
        Their labels; default ``c001``, ``c002``, …
    samples : int
        Samples per configuration.
    seed : int
        Seed of the simulated robot, bias, noise, spikes and pulls.
    actual : (ndarray (P,), ndarray (6,)), optional
        Simulate this robot (parameters and bias at the start) instead of drawing
        one: a held-out recording of the same robot is ``actual=(sim.p_actual, sim.bias)``.

    Returns
    -------
    SimulatedRecording
    """
    from wrenchcal.plan import consecutive_move_times

    q = np.asarray(q, dtype=float)
    ids = tuple(f"c{k + 1:03d}" for k in range(len(q))) if config_ids is None else tuple(config_ids)
    if not isinstance(robot, GravityRobot):
        raise TypeError(f"{robot.name}: no joint speeds to time the moves between configurations")
    speeds = robot.joint_speeds
    moves = np.concatenate([[0.0], consecutive_move_times(q, speeds)])  # O(n): not the (n, n) table of move_times
    model = replace(RecordingModel(), samples=samples, from_tolerances=True)
    return simulate_recording(robot, q, ids, np.array([], dtype=np.intp), model, np.random.default_rng(seed), moves, actual)


def simulate_recording(
    robot: Robot,
    q: Array,
    config_ids: tuple[str, ...],
    identified: NDArray[np.intp],
    model: RecordingModel,
    rng: np.random.Generator,
    move_time: Array | None = None,
    actual: tuple[Array, Array] | None = None,
) -> SimulatedRecording:
    """Simulate recording ``model.samples`` F/T readings at each configuration of ``q`` (n, n_joints), in order.

    Parameters
    ----------
    identified : ndarray of int
        Parameters that get errors (those a calibration identifies).
    move_time : ndarray, shape (n,), optional
        Time to reach each configuration from the previous one, s (0 for the first).
    actual : (ndarray (P,), ndarray (6,)), optional
        The robot's parameters and the sensor bias at ``t = 0`` to simulate, instead
        of drawing them (e.g. a held-out recording of the same robot).
    """
    n = q.shape[0]
    nominal = robot.params.nominal
    if actual is None and model.from_tolerances:
        p_actual = tolerance_parameters(robot, model.errors.length_error, model.mass_error, rng)
        half = np.repeat([model.bias_force, model.bias_torque], 3)
        bias = rng.uniform(-1, 1, 6) * half
    elif actual is None:
        p_actual = actual_parameters(nominal, robot.params.kinds, identified, replace(model.errors, mass_error=model.mass_error), rng)
        half = np.repeat([model.bias_force, model.bias_torque], 3)
        bias = rng.uniform(-1, 1, 6) * half
    else:
        p_actual, bias = (np.asarray(a, dtype=float) for a in actual)
    truth = robot.forward(q, p_actual)
    if not np.all(truth.assembled):
        raise ValueError("a plan configuration cannot be assembled by the simulated robot")
    drift = rng.uniform(-1, 1, 6) * np.repeat([model.drift_force, model.drift_torque], 3)
    moves = np.zeros(n) if move_time is None else np.asarray(move_time, dtype=float)
    dwell = model.samples / model.rate
    arrive = np.cumsum(moves + model.settle) + np.arange(n) * dwell
    t = (arrive[:, None] + np.arange(model.samples)[None, :] / model.rate).reshape(-1)
    sample_config = np.repeat(np.arange(n), model.samples)
    wrench = truth.wrench[sample_config] + bias + drift * t[:, None] + rng.standard_normal((n * model.samples, 6)) * np.asarray(model.sigma)
    spikes = rng.random(n * model.samples) < model.spike_fraction
    axes = rng.integers(0, 6, spikes.sum())
    signs = rng.choice([-1.0, 1.0], spikes.sum())
    sizes = np.where(axes < 3, model.spike_force, model.spike_torque)
    wrench[np.flatnonzero(spikes), axes] += signs * sizes
    pulled = np.sort(rng.choice(n, size=min(model.pulled_configurations, n), replace=False)).astype(np.intp)
    for k in pulled:
        offset = np.zeros(6)
        offset[rng.integers(0, 3)] = rng.choice([-1.0, 1.0]) * model.pull_force
        wrench[sample_config == k] += offset
    recording = Recording(tuple(config_ids), np.asarray(q, dtype=float), sample_config, wrench, t, ())
    return SimulatedRecording(recording, p_actual, bias, drift, spikes, pulled)

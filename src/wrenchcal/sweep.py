"""The design study before a recording session (``wrenchcal sweep``): how many poses, which index, how many samples.

For every cell of a grid (configurations ``n`` × observability index × samples
per configuration × noise factor) and every one of ``K`` simulated robots, the
users' own path is followed:

1. **plan** — DETMAX on the index over the parameters a recording identifies
   (kinematics, sensor bias, tool mass and centre of gravity) on the pool Ω,
   ordered for short joint travel: exactly ``wrenchcal plan --n N --index I
   --seed S [--pool-size M]`` (:func:`wrenchcal.plan.plan_from_blocks`). An
   O1–O5 plan depends on ``(n, index)`` and the pool only, so it is made once per
   ``(n, index)`` and shared by every robot, sample count and noise level; an I or
   I_orient plan (``plan --index I --samples S``: the predicted tool error over the
   target workspace Ω_t, the cell's sensor noise and samples weighing the rows
   against the robot's tolerances) once per ``(n, index, samples, noise)``;
2. **record** — robot ``k`` (drawn as ``simulate-recording`` draws it: every
   parameter nominal + a normal error with the robot's tolerance as σ — the prior
   ``calibrate`` assumes —, the tool's centre of gravity within ±2 mm and its mass
   within ±10 g, a sensor bias within ±1 N / ±0.05 N·m that drifts slowly) records
   the plan with spikes, cable pulls and per-sample noise ``noise × σ`` where
   ``σ`` is ``simulate-recording``'s noise (:class:`wrenchcal.simulate.RecordingModel`:
   the ATI Mini40 accuracy read as 3σ);
3. **calibrate** — :func:`wrenchcal.calibrate.calibrate_recording` with the
   sweep's seed (``wrenchcal calibrate --seed S``); a recording that cannot
   calibrate the robot (:class:`~wrenchcal.errors.CalibrationFailed`) gives a row
   with ``converged`` false;
4. **errors** over the target workspace Ω_t of the calibration's own prediction
   (the 4,000-configuration pools of seed ``S``): ``predicted`` is the
   calibration's predicted RMS TCP position error (first order, from the fit's
   covariance), ``achieved`` the RMS over Ω_t of the true TCP position error of
   the calibrated model against the simulated robot, ``drawing`` the same for the
   nominal model (before calibration); orientation errors (angle of
   ``R_model R_actualᵀ``) likewise.

Randomness: robot ``k`` draws everything (its parameters, bias, drift, noise,
spikes, pulls) from ``SeedSequence(seed).spawn(K)[k]`` — the same robot, and the
same unit noise, in every cell (a paired comparison of the cells) and whatever
``K`` is. Every task carries its seed, so the table is the same, byte for byte,
whatever the number of workers or the scheduler (:func:`wrenchcal.executor.map_tasks`).
"""

from __future__ import annotations

import inspect
import itertools
import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import CalibrationFailed, InputError
from wrenchcal.robots.base import Robot

Array = NDArray[np.float64]

#: Configurations of the pools over which the calibration predicts its accuracy (:func:`wrenchcal.calibrate.predicted_accuracy`).
PREDICTION_POOL = 4000

#: The columns of ``sweep.csv``, in order (docs/sweep.md).
SWEEP_COLUMNS: tuple[str, ...] = (
    "n",
    "index",
    "samples",
    "noise",
    "mc_robot",
    "converged",
    "verdict",
    "predicted_position_rms_mm",
    "drawing_position_rms_mm",
    "achieved_position_rms_mm",
    "drawing_orientation_rms_deg",
    "achieved_orientation_rms_deg",
    "reduced_chi2",
    "flagged_configurations",
    "failure",
)

#: ``on_progress(label, done, total, note)``, as the studies'.
ProgressCallback = Callable[[str, int, int, str], None]


def known_indices() -> tuple[str, ...]:
    """The indices :mod:`wrenchcal.design` supports now (looked up at run time): O1–O5, I and I_orient."""
    from wrenchcal import design

    return tuple(design.DESIGN_INDEX_NAMES)


def plan_key(n: int, index: str, samples: int, noise: float) -> tuple[int, str] | tuple[int, str, int, float]:
    """The key of a cell's plan in :attr:`SweepContext.plans`.

    O1–O5 weigh every wrench row alike, so their plan depends on ``(n, index)``
    only and is shared by every sample count and noise level. I and I_orient
    minimise the predicted tool error of the recording the cell simulates (its
    samples per pose and its sensor noise weigh the rows against the prior), so
    theirs is made per ``(n, index, samples, noise)``.
    """
    from wrenchcal.design import TASK_INDEX_NAMES

    return (n, index, samples, float(noise)) if index in TASK_INDEX_NAMES else (n, index)


@dataclass(frozen=True)
class SweepGrid:
    """The grid of a sweep and its Monte Carlo.

    Attributes
    ----------
    n : tuple of int
        Calibration configurations per plan (``--n``), each ``>= 1``.
    indices : tuple of str
        Observability indices (``--index``), each one of :func:`known_indices`.
    samples : tuple of int
        Samples per configuration (``--samples``), each ``>= 1``.
    noise : tuple of float
        Factors on ``simulate-recording``'s sensor noise σ (``--noise``), each finite and ``> 0``.
    robots : int
        Simulated robots K per cell (``--monte-carlo``), ``>= 1``.
    pool_size : int or None
        Configurations of Ω (``--pool-size``); None takes the robot's workspace data.
    seed : int
        Seed of the pool, the plans, the robots and the calibrations' reference pools.

    Raises
    ------
    InputError
        Naming the option: an empty list, a repeated value, a value out of range
        or an unknown index.
    """

    n: tuple[int, ...]
    indices: tuple[str, ...]
    samples: tuple[int, ...] = (50,)
    noise: tuple[float, ...] = (1.0,)
    robots: int = 20
    pool_size: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for option, values in (("--n", self.n), ("--index", self.indices), ("--samples", self.samples), ("--noise", self.noise)):
            if not values:
                raise InputError(f"{option}: empty list (give comma-separated values)")
            repeated = sorted({str(v) for v in values if list(values).count(v) > 1})
            if repeated:
                raise InputError(f"{option}: repeated value(s) {', '.join(repeated)}")
        for option, values in (("--n", self.n), ("--samples", self.samples)):
            bad = [v for v in values if not isinstance(v, int) or isinstance(v, bool) or v < 1]
            if bad:
                raise InputError(f"{option}: {bad[0]!r} is not an integer >= 1")
        bad_noise = [v for v in self.noise if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0)]
        if bad_noise:
            raise InputError(f"--noise: {bad_noise[0]!r} is not a finite factor > 0 (1.0 = simulate-recording's sensor noise)")
        known = known_indices()
        unknown = [name for name in self.indices if name not in known]
        if unknown:
            raise InputError(f"--index: unknown observability index {', '.join(unknown)} (known: {', '.join(known)})")
        if self.robots < 1:
            raise InputError(f"--monte-carlo: at least 1 robot per cell, got {self.robots}")
        if self.pool_size is not None and self.pool_size < 1:
            raise InputError(f"--pool-size: must be >= 1, got {self.pool_size}")

    def cells(self) -> list[tuple[int, str, int, float]]:
        """``(n, index, samples, noise)`` of every cell, in the table's order."""
        return list(itertools.product(self.n, self.indices, self.samples, self.noise))


@dataclass(frozen=True)
class SweepPlan:
    """The configurations of one ``(n, index)`` plan, in visiting order.

    Attributes
    ----------
    q : ndarray, shape (n, n_joints)
        Joints, SI.
    config_ids : tuple of str
        ``c001`` … in visiting order.
    move_time : ndarray, shape (n,)
        Time to reach each configuration from the previous one (0 for the first), s.
    """

    q: Array
    config_ids: tuple[str, ...]
    move_time: Array


@dataclass(frozen=True)
class SweepContext:
    """What every task of a sweep shares (sent once to each worker).

    Attributes
    ----------
    robot : Robot
    seed : int
        The sweep's seed (calibration reference pools, robot streams).
    selection : ParameterSelection
        The entries of ``(p, bias)`` every calibration fits.
    target_q : ndarray, shape (N_t, n_joints)
        The target workspace Ω_t of the calibrations' predicted accuracy, SI.
    plans : dict of tuple to SweepPlan
        Keyed by :func:`plan_key`: ``(n, index)``, or ``(n, index, samples, noise)`` for I and I_orient.
    pool_size : int
        Configurations of Ω the plans were chosen from.
    """

    robot: Robot
    seed: int
    selection: Any
    target_q: Array
    plans: dict[tuple[int, str] | tuple[int, str, int, float], SweepPlan]
    pool_size: int


@dataclass(frozen=True)
class SweepTask:
    """One calibration of a sweep: the cell and the Monte Carlo robot (1-based), which fix every seed."""

    n: int
    index: str
    samples: int
    noise: float
    mc_robot: int


def robot_generator(seed: int, mc_robot: int) -> np.random.Generator:
    """The generator of Monte Carlo robot ``mc_robot`` (1-based): ``SeedSequence(seed).spawn(K)[mc_robot - 1]`` for any ``K``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(mc_robot - 1,)))


def recording_model(samples: int, noise: float):
    """``simulate-recording``'s :class:`~wrenchcal.simulate.RecordingModel` (robots from the tolerances) with ``samples`` per configuration and σ × ``noise``."""
    from wrenchcal.simulate import RecordingModel

    model = RecordingModel()
    return replace(model, samples=samples, sigma=tuple(noise * s for s in model.sigma), from_tolerances=True)


def _rms(values: Array) -> float:
    return float(np.sqrt(np.mean(values**2)))


def _pose_errors_rms(robot: Robot, target_q: Array, p_model: Array, actual: Any) -> tuple[float | str, float | str]:
    """RMS TCP position (mm) and orientation (deg) error of ``p_model`` against the ``actual`` forward result on Ω_t."""
    from wrenchcal.rotations import rotation_angle

    model = robot.forward(target_q, p_model)
    both = model.assembled & actual.assembled
    if not np.any(both):
        return "", ""
    position = _rms(np.linalg.norm(model.position[both] - actual.position[both], axis=1)) * 1e3
    if model.rotation is None or actual.rotation is None:
        return position, ""
    relative = model.rotation[both] @ np.swapaxes(actual.rotation[both], 1, 2)
    return position, math.degrees(_rms(rotation_angle(relative)))


def calibrate_task(context: SweepContext, task: SweepTask) -> dict[str, object]:
    """Record and calibrate Monte Carlo robot ``task.mc_robot`` on the plan of ``(task.n, task.index)``: one row of ``sweep.csv``."""
    from wrenchcal.calibrate import calibrate_recording
    from wrenchcal.simulate import simulate_recording

    robot = context.robot
    plan = context.plans[plan_key(task.n, task.index, task.samples, task.noise)]
    row: dict[str, object] = {"n": task.n, "index": task.index, "samples": task.samples, "noise": float(task.noise), "mc_robot": task.mc_robot}
    row |= {name: "" for name in SWEEP_COLUMNS[5:]}
    model = recording_model(task.samples, task.noise)
    try:
        sim = simulate_recording(robot, plan.q, plan.config_ids, np.array([], dtype=np.intp), model, robot_generator(context.seed, task.mc_robot), plan.move_time)
    except ValueError as exc:  # the drawn robot cannot assemble a configuration of the plan
        return row | {"converged": False, "failure": f"simulated robot: {exc}"}
    actual = robot.forward(context.target_q, sim.p_actual)
    row["drawing_position_rms_mm"], row["drawing_orientation_rms_deg"] = _pose_errors_rms(robot, context.target_q, robot.params.nominal, actual)
    options: dict[str, Any] = {"seed": context.seed}
    if "selection" in inspect.signature(calibrate_recording).parameters:
        options["selection"] = context.selection
    try:
        cal = calibrate_recording(robot, sim.recording, **options)
    except CalibrationFailed as exc:
        return row | {"converged": False, "failure": str(exc)}
    document = cal.document["calibration"]
    verdict = document.get("verdict", "")
    row["converged"] = bool(cal.success)
    row["verdict"] = verdict if isinstance(verdict, str) else json.dumps(verdict, sort_keys=True)
    row["predicted_position_rms_mm"] = float(document["predicted_position_rms_mm"]["target"]["rms"])
    row["achieved_position_rms_mm"], row["achieved_orientation_rms_deg"] = _pose_errors_rms(robot, context.target_q, cal.p, actual)
    row["reduced_chi2"] = float(document["reduced_chi2"])
    row["flagged_configurations"] = len(document["flagged"])
    return row


@dataclass(frozen=True)
class SweepResult:
    """A sweep's table (:data:`SWEEP_COLUMNS`, one row per cell and robot) and how it was made.

    Attributes
    ----------
    robot : Robot
    grid : SweepGrid
    rows : list of dict
        One per cell and robot, cells in :meth:`SweepGrid.cells` order, robots 1 … K within.
    pool_size : int
        Configurations of Ω the plans were chosen from.
    seconds : float
        Wall time (not written to the table).
    """

    robot: Robot = field(repr=False)
    grid: SweepGrid
    rows: list[dict[str, object]] = field(repr=False)
    pool_size: int
    seconds: float

    @property
    def status(self) -> str:
        """``"ok"``: a sweep that cannot run raises; failed calibrations are rows with ``converged`` false."""
        return "ok"

    @property
    def success(self) -> bool:
        """Always True (see :attr:`status`)."""
        return True

    @property
    def failed(self) -> int:
        """Rows whose calibration failed."""
        return sum(1 for row in self.rows if not row["converged"])

    @property
    def message(self) -> str:
        """One line: cells, robots, calibrations failed."""
        cells = len(self.grid.cells())
        return f"{cells} cells x {self.grid.robots} robots: {len(self.rows)} calibrations, {self.failed} failed"

    def columns(self) -> dict[str, list[object]]:
        """The table as columns (``sweep.csv``)."""
        return {name: [row[name] for row in self.rows] for name in SWEEP_COLUMNS}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the grid, the pool size and the message."""
        return {
            "status": self.status,
            "success": self.success,
            "message": self.message,
            "robot": self.robot.name,
            "n": list(self.grid.n),
            "index": list(self.grid.indices),
            "samples": list(self.grid.samples),
            "noise": list(self.grid.noise),
            "monte_carlo": self.grid.robots,
            "pool_size": self.pool_size,
            "seed": self.grid.seed,
            "failed": self.failed,
        }


def prepare_sweep(robot: Robot, grid: SweepGrid, log: Callable[[str], None] | None = None, on_progress: ProgressCallback | None = None) -> SweepContext:
    """The shared part of a sweep: the pool, the parameter selection, one plan per :func:`plan_key`, the target pool.

    I and I_orient are planned as ``plan --index I --samples S`` plans them
    (:func:`wrenchcal.task_criterion.task_criterion` over the target workspace Ω_t
    drawn with the pool), with the cell's sensor noise.

    Raises
    ------
    InputError
        Naming ``--n`` when an ``n`` is larger than the pool or too small to identify the parameters.
    """
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, select_parameters
    from wrenchcal.design import TASK_INDEX_NAMES
    from wrenchcal.plan import check_plan_size, consecutive_move_times, plan_from_blocks, plan_pool
    from wrenchcal.robots.base import GravityRobot
    from wrenchcal.workspace import make_pools

    if not isinstance(robot, GravityRobot):
        raise TypeError(f"{robot.name}: no workspace sampler and joint speeds to plan with")

    def say(line: str) -> None:
        if log is not None:
            log(line)

    say(f"sampling the pool Ω (seed {grid.seed})")
    whole_q = plan_pool(robot, grid.pool_size, grid.seed, on_progress)
    say("parameters a recording identifies (reference pool)")
    selection = select_parameters(robot, CalibrateSettings(seed=grid.seed), "all")
    free = selection.free
    for n in grid.n:  # fail fast, before the Jacobian
        check_plan_size(n, len(whole_q), len(free))
    say(f"scaled wrench Jacobian over {len(whole_q)} configurations")
    scaled = recording_scaled_blocks(robot, whole_q, free)  # those of make_plan: one Jacobian for every plan
    target_q = plan_pool(robot, grid.pool_size, grid.seed, target=True) if any(index in TASK_INDEX_NAMES for index in grid.indices) else None
    plans: dict[tuple[int, str] | tuple[int, str, int, float], SweepPlan] = {}
    for n, index, samples, noise in grid.cells():
        key = plan_key(n, index, samples, noise)
        if key in plans:
            continue
        criterion = None
        if index in TASK_INDEX_NAMES:
            from wrenchcal.task_criterion import task_criterion

            model = recording_model(samples, noise)
            criterion = task_criterion(robot, index, cast(Array, target_q), scaled, whole_q, augmented=True, sigma=np.asarray(model.sigma), samples=samples)
        plan = plan_from_blocks(robot, whole_q, free, scaled.blocks, n, index, grid.seed, on_progress, log=log, criterion=criterion)
        plans[key] = SweepPlan(plan.q, plan.config_ids, np.concatenate([[0.0], consecutive_move_times(plan.q, robot.joint_speeds)]))
    target = make_pools(robot, PREDICTION_POOL, np.random.default_rng(grid.seed))[1]
    return SweepContext(robot, grid.seed, selection, target.q, plans, len(whole_q))


def run_sweep(
    robot: Robot,
    grid: SweepGrid,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    log: Callable[[str], None] | None = None,
    on_progress: ProgressCallback | None = None,
) -> SweepResult:
    """Run the sweep (module docstring): plans in this process, then the calibrations by :func:`wrenchcal.executor.map_tasks`.

    Parameters
    ----------
    robot : Robot
    grid : SweepGrid
    workers : int
        Processes (1: in this process); with ``scheduler="local"`` the LocalCluster's size.
    scheduler : str, optional
        ``"local"`` or a Dask scheduler address.
    log : callable, optional
        ``log(line)`` for the stages.
    on_progress : callable, optional
        ``on_progress(label, done, total, note)``: the pool, DETMAX, then
        ``("cells", done, total, "ETA … s")`` as cells complete.

    Raises
    ------
    InputError
        For a bad ``workers``/``scheduler`` or an ``n`` the pool cannot serve.
    """
    from wrenchcal.executor import check_executor, map_tasks

    check_executor(workers, scheduler)
    start = time.perf_counter()
    context = prepare_sweep(robot, grid, log, on_progress)
    cells = grid.cells()
    tasks = [SweepTask(n, index, samples, noise, k) for n, index, samples, noise in cells for k in range(1, grid.robots + 1)]
    left = [grid.robots] * len(cells)
    counts = {"tasks": 0, "cells": 0}
    calibrations_start = time.perf_counter()

    def on_done(position: int) -> None:
        counts["tasks"] += 1
        cell = position // grid.robots
        left[cell] -= 1
        if left[cell] == 0:
            counts["cells"] += 1
        if on_progress is not None:
            elapsed = time.perf_counter() - calibrations_start
            eta = elapsed / counts["tasks"] * (len(tasks) - counts["tasks"])
            on_progress("cells", counts["cells"], len(cells), f"({counts['tasks']}/{len(tasks)} calibrations, ETA {eta:.0f} s)")

    if log is not None:
        where = f"Dask scheduler {scheduler}" if scheduler not in (None, "local") else f"{workers} worker(s)" + (" (Dask LocalCluster)" if scheduler == "local" else "")
        log(f"{len(tasks)} calibrations ({len(cells)} cells x {grid.robots} robots) on {where}")
    rows = map_tasks(calibrate_task, tasks, workers, scheduler, shared=context, on_done=on_done)
    return SweepResult(robot, grid, rows, context.pool_size, time.perf_counter() - start)

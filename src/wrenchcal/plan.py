"""Calibration plans: the chosen configurations in an order that keeps joint travel short.

The move time between two configurations is that of the slowest joint,
``max_j |Δq_j| / v_j`` with the joint speeds ``v_j`` of the robot's workspace data
(``[motion]``), so a plan that is short in this metric is quick to run. The order
is a nearest-neighbour tour started at the configuration nearest the middle of
the joint ranges, improved by 2-opt until no reversal shortens it (an open path:
the robot does not return to the start, and 2-opt may move the start).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError

if TYPE_CHECKING:
    from wrenchcal.design import SelectionResult
    from wrenchcal.jacobian import ScaledBlocks
    from wrenchcal.refine import SelectionRefinement
    from wrenchcal.robots.base import Robot
    from wrenchcal.task_criterion import TaskCriterion

Array = NDArray[np.float64]

#: ``progress(label, done, total, note)``: called during the long stages (``total`` 0 for open-ended iterations).
Progress = Callable[[str, int, int, str], None]


def move_times(q: Array, speeds: Array) -> Array:
    """Pairwise move times (n, n), s, for joints ``q`` (n, n_joints) SI and speeds (n_joints,) SI/s."""
    q = np.asarray(q, dtype=float)
    return np.max(np.abs(q[:, None, :] - q[None, :, :]) / speeds, axis=2)


def consecutive_move_times(q: Array, speeds: Array) -> Array:
    """Move times (n − 1,), s, from each configuration of ``q`` (n, n_joints) to the next: O(n) memory.

    Equal to ``move_times(q, speeds)[k, k + 1]``, without the (n, n) table.
    """
    q = np.asarray(q, dtype=float)
    return np.max(np.abs(np.diff(q, axis=0)) / speeds, axis=1) if len(q) > 1 else np.zeros(0)


def path_length(order: NDArray[np.intp], times: Array) -> float:
    """Total move time of visiting ``order``, s."""
    return float(np.sum(times[order[:-1], order[1:]]))


def order_configurations(q: Array, speeds: Array, start: int | None = None, max_passes: int = 100) -> NDArray[np.intp]:
    """A short visiting order of ``q`` (n, n_joints): nearest neighbour, then 2-opt.

    Parameters
    ----------
    q : ndarray, shape (n, n_joints)
    speeds : ndarray, shape (n_joints,)
        Joint speeds, m/s or rad/s.
    start : int, optional
        Start of the nearest-neighbour tour (2-opt may then move it); default the
        configuration nearest the centre of ``q``'s range.
    max_passes : int
        Cap on 2-opt passes.

    Returns
    -------
    ndarray of int, shape (n,)
        A permutation of ``range(n)``.
    """
    times = move_times(q, np.asarray(speeds, dtype=float))
    n = len(times)
    if n <= 2:
        return np.arange(n)
    if start is None:
        centre = (q.min(axis=0) + q.max(axis=0)) / 2
        start = int(np.argmin(np.max(np.abs(q - centre) / speeds, axis=1)))
    order = [start]
    left = set(range(n)) - {start}
    while left:
        here = order[-1]
        nxt = min(left, key=lambda k: (times[here, k], k))
        order.append(nxt)
        left.remove(nxt)
    path = np.array(order, dtype=np.intp)
    for _ in range(max_passes):
        improved = False
        for i in range(0, n - 1):
            b = path[i]
            # reversing path[i:j+1] replaces edges (a,b) and (c,d) by (a,c) and (b,d);
            # at i = 0 there is no a, at the end no d (the path is open at both ends)
            c = path[i + 1 :]
            d = np.append(path[i + 2 :], -1)
            has_d = d >= 0
            d_safe = np.maximum(d, 0)
            gain = np.where(has_d, times[c, d_safe] - times[b, d_safe], 0.0)
            if i > 0:
                a = path[i - 1]
                gain = gain + times[a, b] - times[a, c]
            j = int(np.argmax(gain))
            if gain[j] > 1e-12:
                path[i : i + j + 2] = path[i : i + j + 2][::-1]
                improved = True
        if not improved:
            break
    return path


#: Status of a result that was computed (failures raise instead).
STATUS_OK = "ok"


@dataclass(frozen=True)
class PlanResult:
    """The configurations to visit, chosen by DETMAX and ordered for short joint travel (:func:`make_plan`).

    Attributes
    ----------
    robot : Robot
    index : str
        The observability index maximised (``"O1"`` … ``"O5"``), or the task
        index minimised (``"I"``, ``"I_orient"``: :attr:`value` is ``sqrt(phi)``,
        the predicted RMS error the recording lowers, mm or deg).
    q : ndarray, shape (n, n_joints)
        Joint targets in visiting order, SI (m, rad).
    config_ids : tuple of str, length n
        ``c001``, ``c002``, … in visiting order.
    free : ndarray of int, shape (k,)
        Entries of ``(p, bias)`` the design identifies (kinematics, sensor bias,
        tool mass and centre of gravity).
    pool_size : int
        Configurations of the pool Ω chosen from.
    selection : SelectionResult
        The DETMAX run (rows of the pool, index history).
    move_time_s : float
        Total move time of the ordered plan (slowest joint), s.
    unordered_move_time_s : float
        The same in DETMAX's order, s.
    status : str
        ``"ok"`` (a plan that cannot be made raises :class:`~wrenchcal.errors.InputError`).
    message : str
        One line: configurations and total move time.
    criterion : TaskCriterion or None
        I and I_orient: the criterion minimised (:mod:`wrenchcal.task_criterion`),
        whose :meth:`~wrenchcal.task_criterion.TaskCriterion.predicted_rms` of
        :attr:`value` is the plan's predicted RMS tool error over the target.
    refinement : SelectionRefinement or None
        With ``refine``: the poses moved beyond the pool (:func:`wrenchcal.refine.refine_selection`);
        :attr:`q` holds the refined poses and :attr:`value` their index value.
    """

    robot: Robot = field(repr=False)
    index: str
    q: Array = field(repr=False)
    config_ids: tuple[str, ...]
    free: NDArray[np.intp] = field(repr=False)
    pool_size: int
    selection: SelectionResult = field(repr=False)
    move_time_s: float
    unordered_move_time_s: float
    status: str = STATUS_OK
    message: str = ""
    criterion: TaskCriterion | None = field(default=None, repr=False)
    refinement: SelectionRefinement | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """True when :attr:`status` is ``"ok"``."""
        return self.status == STATUS_OK

    @property
    def value(self) -> float:
        """Value of the index for the plan's configurations (refined ones with ``refine``)."""
        return self.selection.value if self.refinement is None else self.refinement.result.value

    @property
    def predicted_rms(self) -> float | None:
        """I and I_orient: the predicted RMS tool error over the target, mm or deg (None for O1–O5)."""
        return None if self.criterion is None else self.criterion.predicted_rms(self.value)

    def columns(self) -> dict[str, Any]:
        """The plan file's columns: ``config_id``, then the joints in file units (mm, deg)."""
        joints = self.robot.joints
        return {"config_id": list(self.config_ids)} | {c: self.q[:, k] / joints.to_si[k] for k, c in enumerate(joints.columns)}

    def comments(self) -> list[str]:
        """The plan file's ``#`` lines: robot, index value, order and move times."""
        n = len(self.config_ids)
        unit = "" if self.criterion is None else f" {self.criterion.unit}"
        lines = [
            f"robot: {self.robot.name}",
            f"index: {self.index} = {self.value!r}{unit} (DETMAX{'' if self.refinement is None else ', then refined beyond the pool'}, {n} of {self.pool_size} configurations, "
            f"{len(self.free)} parameters incl. sensor bias)",
            f"order: nearest neighbour + 2-opt on move time; total move time {self.move_time_s:.1f} s (unordered {self.unordered_move_time_s:.1f} s)",
        ]
        if self.refinement is not None:
            lines.append(self.refinement.comment())
        if self.criterion is not None:
            lines.append(self.criterion.sentence(self.value))
        return lines

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: status, the index, the move times and the joint targets in file units.

        I and I_orient add ``prediction``
        (:meth:`wrenchcal.task_criterion.TaskCriterion.as_dict`: ``predicted_rms_mm``, …).
        """
        extra = {} if self.criterion is None else {"prediction": self.criterion.as_dict(self.value)}
        if self.refinement is not None:
            extra["refine"] = self.refinement.as_dict(self.robot.joints.columns, self.robot.joints.to_si)
        return {
            "status": self.status,
            "success": self.success,
            "message": self.message,
            "robot": self.robot.name,
            "index": self.index,
            "value": self.value,
            "n": len(self.config_ids),
            "pool_size": self.pool_size,
            "parameters": len(self.free),
            "move_time_s": self.move_time_s,
            "unordered_move_time_s": self.unordered_move_time_s,
            "pool_rows": [int(k) for k in self.selection.indices],
            "configurations": [
                {"config_id": cid} | {c: float(v) for c, v in zip(self.robot.joints.columns, self.q[k] / self.robot.joints.to_si)}
                for k, cid in enumerate(self.config_ids)
            ],
        } | extra


def run_detmax(
    blocks: NDArray[np.floating], n: int, index: str, seed: int, progress: Progress | None = None, target: Array | None = None, prior: Array | None = None,
    greedy: NDArray[np.intp] | None = None,
) -> SelectionResult:
    """DETMAX (:func:`wrenchcal.design.select_configurations`) with a usable message when ``n`` is too small.

    ``target`` and ``prior`` are index I's or I_orient's weight and prior precision
    (:class:`wrenchcal.task_criterion.TaskCriterion`'s ``target`` and ``prior``, on
    its ``blocks``; without ``prior``, ``select_configurations``' default ridge).
    The greedy start is the first ``n`` of ``greedy`` (a greedy order of these
    blocks, :func:`wrenchcal.cache.greedy_order`, at least ``n`` long), else comes
    from the pool cache (the same design either way).

    Raises
    ------
    InputError
        Naming ``--n`` when no ``n`` configurations of the pool identify the parameters.
    """
    from wrenchcal.cache import greedy_order
    from wrenchcal.design import select_configurations

    report = None if progress is None else (lambda it, v: progress(f"DETMAX {index}", it, 0, f"{index} = {v:.6g}"))
    try:
        start = greedy[:n] if greedy is not None and len(greedy) >= n else greedy_order(blocks, n)  # computed once per blocks
        return select_configurations(blocks, n, index=index, rng=np.random.default_rng(seed), progress=report, target=target, prior=prior, start_indices=start)
    except ValueError as exc:
        if "singular" not in str(exc):
            raise
        k = blocks.shape[2]
        raise InputError(
            f"--n {n} is too small: DETMAX found no {n} configurations of the pool that identify the {k} parameters "
            f"(gravity gives about 2 independent equations per configuration for the kinematics); try --n {-(-k // 2)} or more"
        ) from None


def task_weight(robot: Robot, index: str, target_q: Array, blocks: ScaledBlocks) -> Array:
    """The weight ``A`` (m, m) of task index ``index`` over the target configurations ``target_q`` (T, n_joints) SI.

    ``"I"``: :func:`wrenchcal.jacobian.position_task_weight` (TCP position);
    ``"I_orient"``: :func:`wrenchcal.jacobian.orientation_task_weight` (TCP
    orientation, serial arms only). This is the criterion on unweighted rows (up
    to the noise variance, with ``select_configurations``' ridge as prior);
    ``plan`` and ``select`` minimise the physical one,
    :func:`wrenchcal.task_criterion.task_criterion` (sensor noise, tolerances).

    Raises
    ------
    InputError
        ``--index I_orient`` on a robot that is not a serial arm.
    """
    from wrenchcal.design import INDEX_I_ORIENT
    from wrenchcal.jacobian import orientation_task_weight, position_task_weight

    if index != INDEX_I_ORIENT:
        return position_task_weight(robot, target_q, blocks)
    try:
        return orientation_task_weight(robot, target_q, blocks)
    except ValueError:
        raise InputError(f"--index {INDEX_I_ORIENT} is for serial arms (ur5e, panda, URDF/DH robot files): {robot.name} has no tool angular Jacobian; use --index I") from None


def make_plan(
    robot: Robot,
    n: int,
    index: str = "O1",
    seed: int = 0,
    pool: Array | None = None,
    pool_size: int | None = None,
    progress: Progress | None = None,
    *,
    log: Callable[[str], None] | None = None,
    fit: str = "all",
    target_q: Array | None = None,
    samples: int | None = None,
    refine: bool = False,
) -> PlanResult:
    """The calibration configurations to visit on a real robot, ordered to keep joint travel short.

    DETMAX on ``index`` over the parameters a recorded calibration identifies
    (kinematics, sensor bias, tool mass and centre of gravity) on the scaled
    blocks of the pool (Eq. 27), then a nearest-neighbour + 2-opt order on the
    move time (slowest joint). The same arguments give the same plan.

    Parameters
    ----------
    robot : Robot
    n : int
        Configurations to visit, ``>= 1``.
    index : {"O1", "O2", "O3", "O4", "O5", "I", "I_orient"}
        Observability index to maximise, or task index to minimise (I: mean
        predicted TCP position variance over the targets; I_orient: orientation,
        serial arms).
    seed : int
        Seed of the pool sampling, of the identifiable set's reference pool and of DETMAX.
    pool : ndarray, shape (N, n_joints), optional
        Choose from these configurations (SI, valid at nominal) instead of
        sampling Ω from the robot's workspace data.
    pool_size : int, optional
        Size of the sampled Ω (default: the robot's workspace data); ignored with ``pool``.
    progress : callable, optional
        ``progress(label, done, total, note)`` during sampling and DETMAX.
    log : callable, optional
        ``log(line)`` for one-line notes of what is being done.
    fit : {"all", "payload"}
        The parameters the recording is for (``calibrate --fit``): ``"payload"``
        plans for the bias, tool mass and centre of gravity and mounting tilt
        only, which a handful of poses identify.
    target_q : ndarray, shape (T, n_joints), optional
        I and I_orient: the target configurations (SI, valid at nominal); default
        the target workspace Ω_t drawn with the pool (``pool_size``, ``seed``).
        Refused with the other indices.
    samples : int, optional
        I and I_orient: samples per pose the recording will take (default
        ``simulate-recording``'s 50): the criterion is the predicted RMS tool
        error with the sensor's noise and the robot's tolerances
        (:func:`wrenchcal.task_criterion.task_criterion`). Refused with the other indices.
    refine : bool
        O1, I and I_orient: after DETMAX, move the poses beyond the pool while the
        same criterion strictly improves (:func:`wrenchcal.refine.refine_selection`),
        then order them.

    Returns
    -------
    PlanResult

    Raises
    ------
    InputError
        If ``n`` is larger than the pool, or too small to identify the parameters
        (the messages name the CLI's ``--n``).
    """
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, select_parameters
    from wrenchcal.design import TASK_INDEX_NAMES

    if target_q is not None and index not in TASK_INDEX_NAMES:
        raise InputError("--target is used by --index I_orient or --index I only")
    if samples is not None and index not in TASK_INDEX_NAMES:
        raise InputError("--samples is used by --index I_orient or --index I only (O1–O5 weigh every wrench row alike)")
    if refine:
        from wrenchcal.refine import check_refine_index

        check_refine_index(index)
    if index in TASK_INDEX_NAMES and fit != "all":
        raise InputError(f"--index {index} plans for the tool's accuracy, which only the kinematics change: use it with --fit all")
    if pool is None:
        if log is not None:
            log(f"sampling the pool Ω (seed {seed})")
        whole_q = plan_pool(robot, pool_size, seed, progress)
    else:
        from wrenchcal.checks import check_joint_array

        whole_q = check_joint_array(pool, len(robot.joints.columns), "pool")
    free = select_parameters(robot, CalibrateSettings(seed=seed), fit, explain=False).free
    check_plan_size(n, len(whole_q), len(free), fit)
    scaled = recording_scaled_blocks(robot, whole_q, free)
    criterion = None
    if index in TASK_INDEX_NAMES:
        from wrenchcal.task_criterion import task_criterion

        if target_q is None:
            target_q = plan_pool(robot, pool_size, seed, progress, target=True)
        if log is not None:
            log(f"index {index} over {len(target_q)} target configurations")
        criterion = task_criterion(robot, index, target_q, scaled, whole_q, augmented=True, samples=samples)
    return plan_from_blocks(
        robot, whole_q, free, scaled.blocks, n, index, seed, progress, log=log, fit=fit, criterion=criterion, refine_scale=scaled.scale if refine else None
    )


def holdout_configurations(robot: Robot, pool_q: Array, calibration_q: Array, n: int) -> Array:
    """``n`` configurations of the pool far from the calibration's, for a held-out check, in visiting order (n, n_joints) SI.

    Farthest-point selection in the joint space, each joint scaled by its range
    over the pool: every step takes the candidate furthest from the calibration
    configurations and from those already taken, so the held-out set is
    disjoint from the plan (no configuration within 0.5° / 0.5 mm of one of it)
    and spread over the workspace. Deterministic; ordered for short joint travel.

    Raises
    ------
    InputError
        If the pool has fewer than ``n`` configurations away from the plan (naming ``--holdout``).
    """
    from wrenchcal.robots.base import GravityRobot
    from wrenchcal.validate import coinciding_poses

    candidates = pool_q[~coinciding_poses(robot, pool_q, calibration_q)]
    if n > len(candidates):
        raise InputError(f"--holdout {n}: the pool has only {len(candidates)} configurations away from the plan's")
    span = np.ptp(pool_q, axis=0)
    scale = 1.0 / np.where(span > 0, span, 1.0)
    scaled = candidates * scale
    nearest = np.full(len(candidates), np.inf)
    for configuration in calibration_q:
        nearest = np.minimum(nearest, np.linalg.norm(scaled - configuration * scale, axis=1))
    chosen: list[int] = []
    for _ in range(n):
        k = int(np.argmax(nearest))
        chosen.append(k)
        nearest = np.minimum(nearest, np.linalg.norm(scaled - scaled[k], axis=1))
        nearest[k] = -np.inf
    q = candidates[np.array(chosen)]
    if isinstance(robot, GravityRobot):
        q = q[order_configurations(q, robot.joint_speeds)]
    return q


def plan_pool(robot: Robot, pool_size: int | None, seed: int, progress: Progress | None = None, *, target: bool = False) -> Array:
    """The pool Ω a plan of ``seed`` chooses from, joints (N, n_joints) SI (``pool_size`` configurations, default the robot's data; kept in the cache).

    With ``target``, the target workspace Ω_t drawn with it instead (index I's default targets).
    """
    from wrenchcal.cache import make_pools

    pool_progress = None if progress is None else (lambda d, t: progress("pool", d, t, ""))
    return make_pools(robot, pool_size, np.random.default_rng(seed), pool_progress)[1 if target else 0].q


def check_plan_size(n: int, pool_size: int, n_free: int, fit: str = "all") -> None:
    """Refuse ``n`` larger than the pool or too small for ``n_free`` parameters (:class:`InputError` naming ``--n``)."""
    what = "kinematics, bias, mass, centre of gravity" if fit == "all" else "bias, mass, centre of gravity, mounting tilt"
    if n > pool_size:
        raise InputError(f"--n {n} is larger than the pool ({pool_size} configurations)")
    if n * 6 <= n_free:
        raise InputError(f"--n {n} is too small: {n_free} parameters ({what}) need at least {n_free // 6 + 1} configurations")


def plan_from_blocks(
    robot: Robot,
    whole_q: Array,
    free: NDArray[np.intp],
    blocks: NDArray[np.floating],
    n: int,
    index: str = "O1",
    seed: int = 0,
    progress: Progress | None = None,
    *,
    log: Callable[[str], None] | None = None,
    fit: str = "all",
    target: Array | None = None,
    criterion: TaskCriterion | None = None,
    refine_scale: Array | None = None,
) -> PlanResult:
    """:func:`make_plan` on a pool whose scaled Jacobian blocks are already computed (several plans from one pool).

    Parameters
    ----------
    whole_q : ndarray, shape (N, n_joints)
        The pool Ω, SI.
    free : ndarray of int, shape (k,)
        The entries of ``(p, bias)`` the plan is for (:func:`wrenchcal.calibrate.select_parameters`).
    blocks : ndarray, shape (N, 6, k)
        The scaled Jacobian blocks of Ω on ``free`` (:func:`wrenchcal.jacobian.scaled_blocks`).
    n, index, seed, progress, log, fit
        As :func:`make_plan`.
    target : ndarray, shape (k, k), optional
        I and I_orient without ``criterion``: the weight on ``blocks``' columns
        (:func:`task_weight`; unweighted rows, ridge prior).
    criterion : TaskCriterion, optional
        I and I_orient: DETMAX runs on its blocks, weight and prior instead
        (:func:`wrenchcal.task_criterion.task_criterion` of these blocks), and the
        result carries its predicted error.
    refine_scale : ndarray, shape (k,), optional
        The blocks' column scale: given, the DETMAX poses are refined beyond the pool
        (O1, or I / I_orient with ``criterion``; :func:`wrenchcal.refine.refine_selection`)
        before they are ordered.
    """
    from wrenchcal.robots.base import GravityRobot

    check_plan_size(n, len(whole_q), len(free), fit)
    if log is not None:
        log(f"DETMAX on {index}: {n} of {len(whole_q)} configurations, {len(free)} parameters")
    if criterion is not None:
        selection = run_detmax(criterion.blocks, n, index, seed, progress, criterion.target, criterion.prior)
    else:
        selection = run_detmax(blocks, n, index, seed, progress, target)
    chosen_q = whole_q[np.asarray(selection.indices)]
    refinement = None
    value = selection.value
    if refine_scale is not None:
        from wrenchcal.refine import recording_block_function, refine_selection

        if log is not None:
            log(f"refining the {n} poses beyond the pool on {index}")
        report = None if progress is None else (lambda it, v: progress(f"refine {index}", it, 0, f"{index} = {v:.6g}"))
        refinement = refine_selection(
            robot, free, refine_scale, chosen_q, index, criterion, block_function=recording_block_function(robot, free, refine_scale), progress=report
        )
        if log is not None:
            log(refinement.comment())
        chosen_q, value = refinement.result.q, refinement.result.value
    if not isinstance(robot, GravityRobot):
        raise TypeError(f"{robot.name}: no joint speeds to order the plan by")
    speeds = robot.joint_speeds
    order = order_configurations(chosen_q, speeds)
    times = move_times(chosen_q, speeds)
    total = path_length(order, times)
    return PlanResult(
        robot=robot,
        index=index,
        q=chosen_q[order],
        config_ids=tuple(f"c{k + 1:03d}" for k in range(n)),
        free=free,
        pool_size=len(whole_q),
        selection=selection,
        move_time_s=total,
        unordered_move_time_s=path_length(np.arange(n), times),
        message=f"{n} configurations, total move time {total:.1f} s"
        + ("" if criterion is None else f", predicted RMS {criterion.quantity} error {criterion.predicted_rms(value):.3g} {criterion.unit}"),
        criterion=criterion,
        refinement=refinement,
    )

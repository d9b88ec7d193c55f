r"""Poses beyond the pool: continuous refinement of a DETMAX design (issue 11).

DETMAX (:mod:`wrenchcal.design`) chooses ``n`` configurations among the ``N`` of a
pool.  Here every chosen pose is then moved continuously, within
the joint limits and the workspace limits, to improve the same smooth criterion
DETMAX optimised, on the same column-scaled blocks and with the same fixed prior:

* O1: maximise :math:`\log\det M`, :math:`M = \sum_i J_i^T J_i` (``n`` fixed, so
  this is O1 of paper Eq. 25 up to a constant);
* I and I_orient: minimise :math:`\phi = \mathrm{tr}(A C)`, :math:`C = (M + \Pi)^{-1}`.

Gradient
--------
With :math:`\partial J_i / \partial q_{ik}` (``r x m``) the derivative of pose ``i``'s
scaled block with respect to its joint ``k``, and :math:`dM = \sum_i (dJ_i^T J_i +
J_i^T dJ_i)`,

.. math::

    \frac{\partial \log\det M}{\partial q_{ik}} = 2\,\langle J_i M^{-1}, \partial_{ik} J_i \rangle,
    \qquad
    \frac{\partial \phi}{\partial q_{ik}} = -\mathrm{tr}(C A C\, dM) = -2\,\langle J_i C A C, \partial_{ik} J_i \rangle,

with :math:`\langle X, Y\rangle = \sum X \odot Y`.  The model's Jacobians are exact
with respect to the parameters (forward-mode duals), not the joints, so
:math:`\partial_{ik} J_i` is the central difference of the analytic block,
:math:`(J_i(q + h e_k) - J_i(q - h e_k)) / 2h` with ``h = difference_step`` (1e-5 rad,
or m for a prismatic joint): truncation :math:`O(h^2)`, rounding :math:`O(\epsilon / h)`.
Against a Richardson extrapolation, on 50 pool poses, the largest error is 4e-9 of
the largest entry on the MedRUE (1e-4 gives 4e-7: the truncation dominates) and 3e-11
on the UR5e; the tests compare the gradient with central differences of the criterion
itself at 1e-6 of its largest entry.

Steps (per-pose bounded steps)
------------------------------
A pose is moved in coordinates in which its workspace's limits are a box: the tool
pose :math:`x = (x, y, z, \alpha, \beta, \gamma)` for a Cartesian workspace (the
MedRUE: Ω's x, y ranges, lowest to highest layer, orientation ranges; the
configuration from the closed-form inverse kinematics), the joints in their
sampling box for a joint-box workspace (serial arms).  The joint gradient is
chained to them, :math:`g_x = (\partial q/\partial x)^T g_q`
(:math:`\partial q/\partial x` the inverse of central differences of the forward
pose), and a step is projected onto the box by clipping, so a pose on a limit (a
D-optimal design sits on the lowest and highest layers) slides along it.

Each pose has its own trust radius ``t_i``: its largest move, as a fraction of each
coordinate's range.  An iteration computes the gradient at the current design and,
for every pose, the projected steps :math:`x_i' = \mathrm{clip}(x_i + t_i\, w \odot
d)` (:math:`w` the ranges) along ``1 + 2d`` directions :math:`d`: the steepest
descent of the range-scaled gradient, the same without each one coordinate, and
each coordinate alone (each scaled to a largest entry of 1) — a limit that the
coordinates do not box (the MedRUE's transmission, knee and universal-joint
angles) stops the first and often not the others.  Of the steps that keep the pose
valid (joint limits, the robot's ``forward(q).valid``, the workspace's
``contains``) and distinct from every other pose (not within 0.5° / 0.5 mm on every
joint, as ``validate``'s coinciding poses), the one of the largest first-order
decrease is the pose's proposal, kept only if moving that pose alone, the others
fixed, strictly improves the criterion (computed exactly).  A pose whose proposal is kept doubles its radius (up to
``max_step``), the others halve it.  The kept proposals are then applied together if
that strictly improves the criterion, else the best half of them by their own gain,
and so on down to the single best one, which improves it by construction.  So every
accepted iteration strictly improves the criterion, every pose stays valid and
distinct, and the result is never worse than the pool-only design.

The search stops when every radius is below ``min_step`` (after ``restarts`` resets
of the radii), after ``max_iterations``, or when ``patience`` iterations in a row
improve the criterion by less than ``min_relative_improvement`` (relative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError

if TYPE_CHECKING:
    from wrenchcal.observability import ObservabilityIndices
    from wrenchcal.robots.base import Robot

Array = NDArray[np.float64]

#: The indices ``--refine`` works on: the smooth ones.
REFINE_INDEX_NAMES: tuple[str, ...] = ("O1", "I", "I_orient")

#: ``blocks(q)``: the scaled blocks (k, r, m) of configurations ``q`` (k, n_joints) SI.
BlockFunction = Callable[[Array], Array]
#: ``valid(q)``: which configurations ``q`` (k, n_joints) SI a design may hold, (k,).
ValidityFunction = Callable[[Array], NDArray[np.bool_]]
#: ``progress(iteration, value)``: after every iteration, with the index value of the design.
RefineProgress = Callable[[int, float], None]

STOP_SMALL_STEPS = "every pose's step below min_step"
STOP_MAX_ITERATIONS = "max_iterations reached"
STOP_STALLED = "improvement below min_relative_improvement for patience iterations"


@dataclass(frozen=True)
class RefineSettings:
    """Settings of :func:`refine_design`.

    Attributes
    ----------
    initial_step : float
        Every pose's first trust radius: its largest joint move, as a fraction of
        each joint's range.
    max_step : float
        Largest trust radius, same unit.
    min_step : float
        A pose whose radius falls below this no longer moves; when every pose's
        has, all radii start again at ``initial_step`` (a pose blocked by a limit
        may move again once the others have), at most ``restarts`` times, then the
        search stops.
    restarts : int
        See ``min_step``.
    max_iterations : int
        Cap on iterations (one gradient each).
    min_relative_improvement : float
        An iteration that lowers the minimised loss (``-log det M`` or ``log phi``)
        by less than this (a relative change of ``det M`` or ``phi``) counts as stalled.
    patience : int
        Consecutive stalled iterations that stop the search.
    difference_step : float
        ``h`` of the central differences of the analytic blocks with respect to the
        joints, rad (m for a prismatic joint).
    """

    initial_step: float = 0.02
    max_step: float = 0.2
    min_step: float = 1e-5
    restarts: int = 3
    max_iterations: int = 200
    min_relative_improvement: float = 1e-5
    patience: int = 5
    difference_step: float = 1e-5

    def __post_init__(self) -> None:
        if not (0 < self.min_step <= self.initial_step <= self.max_step <= 1):
            raise ValueError("refine: need 0 < min_step <= initial_step <= max_step <= 1")
        if self.max_iterations < 0 or self.patience < 1 or self.restarts < 0:
            raise ValueError("refine: max_iterations and restarts must be >= 0 and patience >= 1")
        if not (self.min_relative_improvement >= 0 and self.difference_step > 0):
            raise ValueError("refine: min_relative_improvement must be >= 0 and difference_step > 0")


@dataclass(frozen=True)
class Criterion:
    """The criterion DETMAX optimised, on fixed scaled blocks: what :func:`refine_design` minimises.

    Attributes
    ----------
    index : {"O1", "I", "I_orient"}
    target : ndarray, shape (m, m), or None
        I and I_orient: the weight ``A``.
    prior : ndarray, shape (m,), or None
        I and I_orient: the diagonal prior precision ``Pi``.
    """

    index: str
    target: Array | None = None
    prior: Array | None = None

    def __post_init__(self) -> None:
        if self.index not in REFINE_INDEX_NAMES:
            raise ValueError(f"refine: index must be one of {REFINE_INDEX_NAMES}; got {self.index!r}")
        if self.index != "O1" and (self.target is None or self.prior is None):
            raise ValueError(f"refine: index {self.index} needs its target weight and prior")

    def _regularised(self, info: Array) -> Array:
        return info if self.prior is None else info + np.diag(self.prior)

    def loss(self, info: Array) -> Array:
        """The minimised loss of information matrices ``info`` (..., m, m): ``-log det M`` (O1) or ``log phi``; ``inf`` where singular."""
        if self.index == "O1":
            sign, logdet = np.linalg.slogdet(info)
            return np.where(sign > 0, -logdet, np.inf)
        assert self.target is not None
        phi = np.trace(np.linalg.solve(self._regularised(info), np.broadcast_to(self.target, info.shape)), axis1=-2, axis2=-1)
        return np.where(phi > 0, np.log(np.abs(phi)), np.inf)

    def gradient(self, blocks: Array, d_blocks: Array) -> tuple[float, Array]:
        """The loss of the design ``blocks`` (n, r, m) and its gradient (n, n_joints) from ``d_blocks`` (n, n_joints, r, m)."""
        info = np.einsum("nri,nrj->ij", blocks, blocks)
        loss = float(self.loss(info))
        if not math.isfinite(loss):
            raise ValueError("refine: the design's information matrix is singular")
        if self.index == "O1":
            weight = np.linalg.inv(info)  # d(-log det M) = -tr(M^-1 dM)
            scale = -2.0
        else:
            assert self.target is not None
            inverse = np.linalg.inv(self._regularised(info))
            weight = inverse @ self.target @ inverse  # d log phi = -tr(C A C dM) / phi
            scale = -2.0 / math.exp(loss)
        return loss, scale * np.einsum("nrm,nkrm->nk", blocks @ weight, d_blocks)


def o1_value(loss: float, n: int, m: int) -> float:
    """O1 (paper Eq. 25) of a design of ``n`` poses and ``m`` parameters whose loss is ``-log det M``."""
    return math.exp(-loss / (2 * m)) / math.sqrt(n)


def index_value(criterion: Criterion, loss: float, n: int, m: int) -> float:
    """The index value DETMAX reports for ``loss``: O1, or ``sqrt(phi)`` for I and I_orient."""
    return o1_value(loss, n, m) if criterion.index == "O1" else math.exp(0.5 * loss)


def block_derivatives(block_function: BlockFunction, q: Array, step: float) -> tuple[Array, Array]:
    """The blocks of ``q`` (n, n_joints) and their central differences with respect to each joint.

    Returns
    -------
    blocks : ndarray, shape (n, r, m)
    d_blocks : ndarray, shape (n, n_joints, r, m)
        ``(J(q + h e_k) - J(q - h e_k)) / 2h``, ``h = step``.
    """
    n, joints = q.shape
    shifts = np.eye(joints) * step
    shifted = np.concatenate([q, (q[:, None, :] + shifts).reshape(-1, joints), (q[:, None, :] - shifts).reshape(-1, joints)])
    blocks = np.asarray(block_function(shifted), dtype=float)
    centre, plus, minus = blocks[:n], blocks[n : n + n * joints], blocks[n + n * joints :]
    d_blocks = ((plus - minus) / (2 * step)).reshape(n, joints, *blocks.shape[1:])
    return centre, d_blocks


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine_design`.

    Attributes
    ----------
    q : ndarray, shape (n, n_joints)
        The refined poses, SI, in the order of the start design.
    q_start : ndarray, shape (n, n_joints)
        The start (pool-only) poses.
    index : str
    value_start, value : float
        Index value of the start and refined designs (O1, or ``sqrt(phi)`` for I and I_orient).
    loss_history : ndarray, shape (iterations + 1,)
        The minimised loss after each iteration (non-increasing).
    iterations : int
    moved_poses : int
        Poses that moved.
    held_poses : int
        Poses outside the limits from the start (a ``--pool`` of the user's own), never moved.
    evaluations : int
        Criterion evaluations of trial designs (single-pose trials and combined steps).
    stop_reason : str
    """

    q: Array = field(repr=False)
    q_start: Array = field(repr=False)
    index: str
    value_start: float
    value: float
    loss_history: Array = field(repr=False)
    iterations: int
    moved_poses: int
    held_poses: int
    evaluations: int
    stop_reason: str

    @property
    def status(self) -> str:
        """Why the search stopped (:attr:`stop_reason`)."""
        return self.stop_reason

    @property
    def success(self) -> bool:
        """Always True: the refined design is never worse than the start."""
        return True

    @property
    def improved(self) -> bool:
        """True when the refined design is strictly better than the start."""
        return bool(self.loss_history[-1] < self.loss_history[0])

    @property
    def ratio(self) -> float:
        """How much better the refined design is: O1 after / before, or ``sqrt(phi)`` before / after (≥ 1)."""
        return self.value / self.value_start if self.index == "O1" else self.value_start / self.value

    @property
    def message(self) -> str:
        """One line: the index before and after, iterations, poses moved."""
        return (
            f"refined {self.index}: {self.value_start:.6g} -> {self.value:.6g} ({self.ratio:.4f}x) in {self.iterations} iterations, "
            f"{self.moved_poses} of {self.q.shape[0]} poses moved" + (f", {self.held_poses} held outside the limits" if self.held_poses else "")
        )

    def joint_moves(self, to_file: Array) -> Array:
        """Each pose's joint moves (n, n_joints) in file units (mm, deg): ``(q - q_start) / to_file``."""
        return (self.q - self.q_start) / np.asarray(to_file, dtype=float)

    def as_dict(self, columns: tuple[str, ...], to_file: Array) -> dict[str, object]:
        """JSON-ready summary, joint moves named by the robot's joint ``columns`` in file units (``to_file``: the joints' ``to_si``)."""
        moves = np.abs(self.joint_moves(to_file))
        return {
            "index": self.index,
            "value_before": self.value_start,
            "value_after": self.value,
            "ratio": self.ratio,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "moved_poses": self.moved_poses,
            "held_poses": self.held_poses,
            "stop_reason": self.stop_reason,
            "loss_history": [float(v) for v in self.loss_history],
            "max_joint_move": {c: float(moves[:, k].max(initial=0.0)) for k, c in enumerate(columns)},
            "joint_moves": [{c: float(v) for c, v in zip(columns, row)} for row in self.joint_moves(to_file)],
        }


def _coincides(q: Array, others: Array, tolerance: Array) -> NDArray[np.bool_]:
    """Which rows of ``q`` (k, J) are within ``tolerance`` (J,) SI on every joint of some row of ``others`` (l, J), (k,)."""
    if others.shape[0] == 0:
        return np.zeros(q.shape[0], dtype=bool)
    return np.any(np.all(np.abs(q[:, None, :] - others[None, :, :]) < tolerance, axis=2), axis=1)


class Coordinates(Protocol):
    """The coordinates a pose is moved in, in which the workspace's own limits are a box.

    Attributes
    ----------
    lower, upper : ndarray, shape (d,)
        The box, SI; a coordinate whose range spans a full turn is periodic (wrapped, not clipped).
    """

    @property
    def lower(self) -> Array: ...  # noqa: E704

    @property
    def upper(self) -> Array: ...  # noqa: E704

    def of(self, q: Array) -> Array:  # noqa: E704
        """Coordinates (k, d) of configurations ``q`` (k, n_joints)."""
        ...

    def joints(self, x: Array) -> tuple[Array, NDArray[np.bool_]]:  # noqa: E704
        """Configurations (k, n_joints) of coordinates ``x`` (k, d), and where they exist (k,)."""
        ...

    def joint_jacobian(self, q: Array) -> Array:  # noqa: E704
        """``∂q/∂x`` (k, n_joints, d) at configurations ``q`` (k, n_joints)."""
        ...


@dataclass(frozen=True)
class JointCoordinates:
    """The joints themselves, in a box (serial arms: the joint-box workspace)."""

    lower: Array
    upper: Array

    def of(self, q: Array) -> Array:
        """``q`` itself."""
        return np.array(q, dtype=float)

    def joints(self, x: Array) -> tuple[Array, NDArray[np.bool_]]:
        """``x`` itself, everywhere defined."""
        return np.array(x, dtype=float), np.ones(x.shape[0], dtype=bool)

    def joint_jacobian(self, q: Array) -> Array:
        """The identity."""
        return np.broadcast_to(np.eye(q.shape[1]), (q.shape[0], q.shape[1], q.shape[1])).copy()


def _wrap(angle: Array) -> Array:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _project(x: Array, lower: Array, upper: Array) -> Array:
    """Clip ``x`` (k, d) into the box; coordinates spanning a full turn are wrapped into it instead."""
    periodic = upper - lower >= 2 * math.pi - 1e-12  # as refine_design's
    out = np.clip(x, lower, upper)
    out[:, periodic] = lower[periodic] + np.mod(x[:, periodic] - lower[periodic], 2 * math.pi)
    return out


def _directions(scaled: Array) -> tuple[NDArray[np.intp], Array]:
    """Each pose's step directions from its range-scaled gradients ``scaled`` (k, d): ``(pose of each (c,), direction (c, d))``.

    The steepest descent, then, in case a limit the coordinates do not box stops it,
    the same without each one coordinate and along each coordinate alone; each
    direction scaled to a largest entry of 1, zero ones left out.
    """
    k, d = scaled.shape
    masks = np.vstack([np.ones((1, d)), 1.0 - np.eye(d), np.eye(d)])  # (1 + 2d, d)
    directions = -(scaled[:, None, :] * masks[None, :, :])
    largest = np.max(np.abs(directions), axis=2)
    keep = largest > 0
    slots = np.broadcast_to(np.arange(k)[:, None], keep.shape)[keep]
    return slots.astype(np.intp), directions[keep] / largest[keep][:, None]


def refine_design(
    q_start: Array,
    block_function: BlockFunction,
    criterion: Criterion,
    valid: ValidityFunction,
    coordinates: Coordinates,
    same_pose: Array,
    *,
    settings: RefineSettings = RefineSettings(),
    progress: RefineProgress | None = None,
) -> RefineResult:
    """Move the poses of a design continuously to improve its criterion (module notes).

    Parameters
    ----------
    q_start : ndarray, shape (n, n_joints)
        The DETMAX design, SI; a pose that is not ``valid`` is held where it is.
    block_function : callable
        ``blocks(q)`` (k, r, m): the scaled blocks DETMAX chose on, for any configurations.
    criterion : Criterion
    valid : callable
        ``valid(q)`` (k,): which configurations a design may hold (see :func:`pose_validity`).
    coordinates : Coordinates
        What a step moves and projects onto its box: the joints (:class:`JointCoordinates`)
        or the tool pose (:class:`PoseCoordinates`); the joints' gradient is chained to them.
    same_pose : ndarray, shape (n_joints,)
        Two poses within this on every joint (SI) are the same pose: none is allowed.
    settings : RefineSettings
    progress : callable, optional
        ``progress(iteration, value)`` after each iteration.

    Returns
    -------
    RefineResult

    Raises
    ------
    ValueError
        If the start design's information matrix is singular.
    """
    q = np.array(q_start, dtype=float)
    n = q.shape[0]
    lower, upper = np.asarray(coordinates.lower, dtype=float), np.asarray(coordinates.upper, dtype=float)
    span = upper - lower
    periodic = span >= 2 * math.pi - 1e-12
    held = ~valid(q)  # outside the limits already (a pool of the user's own): stays where it is
    radius = np.where(held, 0.0, settings.initial_step)
    blocks, d_blocks = block_derivatives(block_function, q, settings.difference_step)
    m = blocks.shape[2]
    loss, grad = criterion.gradient(blocks, d_blocks)
    history = [loss]
    evaluations = 0
    stalled = 0
    restarts = 0
    stop = STOP_MAX_ITERATIONS
    iterations = 0
    for iterations in range(1, settings.max_iterations + 1):
        if np.all(radius < settings.min_step) and restarts < settings.restarts:
            radius[~held] = settings.initial_step
            restarts += 1
        active = np.flatnonzero(radius >= settings.min_step)
        if active.size == 0:
            stop, iterations = STOP_SMALL_STEPS, iterations - 1
            break
        here = q[active]
        scaled = np.einsum("kj,kjd->kd", grad[active], coordinates.joint_jacobian(here)) * span  # the gradient in coordinates / range
        slots, directions = _directions(scaled)
        x_here = coordinates.of(here)
        trial_x = _project(x_here[slots] + radius[active[slots], None] * directions * span, lower, upper)
        candidates, ok = coordinates.joints(trial_x)
        if np.any(ok):
            ok[ok] = valid(candidates[ok])
        close = np.all(np.abs(candidates[:, None, :] - q[None, :, :]) < same_pose, axis=2)  # distinct from every other pose
        close[np.arange(slots.size), active[slots]] = False
        ok &= ~np.any(close, axis=1)
        step = trial_x - x_here[slots]
        step[:, periodic] = _wrap(step[:, periodic])
        predicted = np.where(ok, np.sum(scaled[slots] * step / span, axis=1), np.inf)  # first-order change of the loss
        best = np.full(active.size, -1)  # each pose's valid candidate of the largest predicted decrease
        for c in np.argsort(predicted, kind="stable"):
            if predicted[c] >= 0:
                break
            if best[slots[c]] < 0:
                best[slots[c]] = c
        proposing = best >= 0
        trial = np.array(here)
        trial[proposing] = candidates[best[proposing]]
        info = np.einsum("nri,nrj->ij", blocks, blocks)
        gains = np.full(active.size, -np.inf)
        if np.any(proposing):
            rows = active[proposing]
            new_blocks = np.asarray(block_function(trial[proposing]), dtype=float)
            single = info - np.einsum("nri,nrj->nij", blocks[rows], blocks[rows]) + np.einsum("nri,nrj->nij", new_blocks, new_blocks)
            gains[proposing] = loss - criterion.loss(single)
            evaluations += rows.size
        better = gains > 0
        radius[active[better]] = np.minimum(2 * radius[active[better]], settings.max_step)
        radius[active[~better]] /= 2
        new_loss = loss
        if np.any(better):
            order = np.flatnonzero(better)[np.argsort(-gains[better], kind="stable")]
            count = order.size
            while count >= 1:
                chosen = order[:count]
                moved_q = trial[chosen]
                keep = np.ones(count, dtype=bool)  # moved poses distinct among themselves: the better one stays
                for a in range(1, count):
                    keep[a] = not _coincides(moved_q[a : a + 1], moved_q[:a][keep[:a]], same_pose)[0]
                chosen, moved_q = chosen[keep], moved_q[keep]
                candidate = q.copy()
                candidate[active[chosen]] = moved_q
                candidate_blocks = blocks.copy()
                candidate_blocks[active[chosen]] = np.asarray(block_function(moved_q), dtype=float)
                candidate_loss = float(criterion.loss(np.einsum("nri,nrj->ij", candidate_blocks, candidate_blocks)))
                evaluations += 1
                if candidate_loss < loss:
                    q, new_loss = candidate, candidate_loss
                    break
                count //= 2
        if new_loss < loss:
            blocks, d_blocks = block_derivatives(block_function, q, settings.difference_step)
            new_loss, grad = criterion.gradient(blocks, d_blocks)
        stalled = stalled + 1 if loss - new_loss <= settings.min_relative_improvement else 0  # the loss is a log: a relative change
        loss = min(loss, new_loss)
        history.append(loss)
        if progress is not None:
            progress(iterations, index_value(criterion, loss, n, m))
        if stalled >= settings.patience:
            stop = STOP_STALLED
            break
    moved = int(np.count_nonzero(np.any(q != np.asarray(q_start), axis=1)))
    return RefineResult(
        q=q,
        q_start=np.array(q_start, dtype=float),
        index=criterion.index,
        value_start=index_value(criterion, history[0], n, m),
        value=index_value(criterion, history[-1], n, m),
        loss_history=np.array(history),
        iterations=iterations,
        moved_poses=moved,
        held_poses=int(np.count_nonzero(held)),
        evaluations=evaluations,
        stop_reason=stop,
    )


# ----------------------------------------------------------------- robots


def joint_bounds(robot: Robot) -> tuple[Array, Array]:
    """The joint bounds (n_joints,) x 2, SI, that refined poses stay within.

    A joint-box workspace (serial arms): its sampling box (within the joint limits).
    Otherwise the robot's joint limits (the MedRUE's ``limits``).

    Raises
    ------
    TypeError
        For a robot with neither.
    """
    from wrenchcal.workspace import JointBoxWorkspace

    workspace = getattr(robot, "workspace", None)
    if isinstance(workspace, JointBoxWorkspace):
        return np.asarray(workspace.lower, dtype=float), np.asarray(workspace.upper, dtype=float)
    limits = getattr(robot, "limits", None)
    if limits is not None:
        return np.asarray(limits.joint_min, dtype=float), np.asarray(limits.joint_max, dtype=float)
    raise TypeError(f"{robot.name}: no joint bounds to refine poses within")


def pose_validity(robot: Robot) -> ValidityFunction:
    """``valid(q)`` (k,): within :func:`joint_bounds`, the robot's ``forward(q).valid`` and its workspace's ``contains``, at nominal."""
    lower, upper = joint_bounds(robot)
    workspace = getattr(robot, "workspace")

    def valid(q: Array) -> NDArray[np.bool_]:
        q = np.asarray(q, dtype=float)
        inside = np.all((q >= lower) & (q <= upper), axis=1)
        return inside & robot.forward(q).valid & workspace.contains(robot, q)

    return valid


def same_pose_tolerance(robot: Robot) -> Array:
    """Joint differences (n_joints,) SI under which two poses are one (0.5° / 0.5 mm, as ``validate``'s coinciding poses)."""
    from wrenchcal.validate import SAME_POSE_TOLERANCE

    return SAME_POSE_TOLERANCE * np.asarray(robot.joints.to_si, dtype=float)


def wrench_block_function(robot: Robot, free: NDArray[np.intp], scale: Array) -> BlockFunction:
    """The scaled blocks of ``select``: ``∂wrench/∂p[:, free] / scale`` at nominal, for any configurations."""
    nominal = robot.params.nominal

    def blocks(q: Array) -> Array:
        return np.asarray(robot.jacobians(q, nominal).d_wrench[:, :, free], dtype=float) / scale

    return blocks


def recording_block_function(robot: Robot, free: NDArray[np.intp], scale: Array) -> BlockFunction:
    """The scaled blocks of ``plan``: the ``(p, bias)`` Jacobian at nominal, zero bias, on ``free``, divided by ``scale``.

    As :func:`wrenchcal.cache.recording_scaled_blocks` (``calibrate.nominal_augmented_jacobian``), for any configurations.
    """
    from wrenchcal.calibrate import nominal_augmented_jacobian


    def blocks(q: Array) -> Array:
        jacobian = nominal_augmented_jacobian(robot, q)
        return np.asarray(jacobian[:, :, free], dtype=float) / scale

    return blocks


def detmax_default_prior(blocks: Array, ridge: float | None = None) -> Array:
    """The prior precision (m,) DETMAX's index I uses when none is given: ``ridge * diag(M_pool) / N`` of the pool ``blocks`` (N, r, m)."""
    from wrenchcal.design import DetmaxSettings

    ridge = DetmaxSettings().ridge if ridge is None else ridge
    squares = np.zeros(blocks.shape[2])
    for start in range(0, blocks.shape[0], 16384):
        part = np.asarray(blocks[start : start + 16384], dtype=float)
        squares += np.einsum("nrj,nrj->j", part, part)
    return ridge * squares / blocks.shape[0]


def check_refine_index(index: str) -> None:
    """Refuse ``--refine`` with a non-smooth index (:class:`InputError`, one line)."""
    if index not in REFINE_INDEX_NAMES:
        raise InputError("--refine needs a smooth index: O1, I or I_orient")


class PoseCoordinates:
    """The tool pose ``(x, y, z, α, β, γ)`` (world frame, m and rad) of a robot with a Cartesian workspace (the MedRUE).

    Ω's limits are a box in these coordinates (x, y ranges, lowest to highest layer
    z, the α, β, γ ranges; γ over a full turn is periodic), so a projected step
    slides along a limit instead of stopping at it.  Configurations come from the
    robot's closed-form inverse kinematics; ``∂q/∂x`` is the inverse of the central
    differences (step ``step``) of the forward pose with respect to the joints.
    """

    def __init__(self, robot: Robot, whole: dict, step: float = 1e-6) -> None:
        layers = [z * 1e-3 for z in whole["layers_z_mm"]]
        mm, deg = 1e-3, math.pi / 180.0
        self.robot = robot
        self.step = step
        self.lower = np.array([whole["x_mm"][0] * mm, whole["y_mm"][0] * mm, min(layers)] + [whole[k][0] * deg for k in ("alpha_deg", "beta_deg", "gamma_deg")])
        self.upper = np.array([whole["x_mm"][1] * mm, whole["y_mm"][1] * mm, max(layers)] + [whole[k][1] * deg for k in ("alpha_deg", "beta_deg", "gamma_deg")])

    def of(self, q: Array) -> Array:
        """Tool positions and Euler angles (k, 6) of configurations ``q`` (k, 6)."""
        from wrenchcal.rotations import euler_xyz_angles

        result = self.robot.forward(q)
        assert result.rotation is not None
        return np.column_stack([result.position, *euler_xyz_angles(result.rotation)])

    def joints(self, x: Array) -> tuple[Array, NDArray[np.bool_]]:
        """The inverse kinematics of poses ``x`` (k, 6): configurations and where they are valid."""
        from wrenchcal.rotations import euler_xyz

        inverse = getattr(self.robot, "inverse")
        solution = inverse(x[:, :3], euler_xyz(x[:, 3], x[:, 4], x[:, 5]))
        return np.nan_to_num(solution.q), np.asarray(solution.valid, dtype=bool)

    def joint_jacobian(self, q: Array) -> Array:
        """``∂q/∂x`` (k, 6, 6): the (pseudo-)inverse of the forward pose's central differences."""
        k, joints = q.shape
        shifts = np.eye(joints) * self.step
        plus = self.of((q[:, None, :] + shifts).reshape(-1, joints)).reshape(k, joints, -1)
        minus = self.of((q[:, None, :] - shifts).reshape(-1, joints)).reshape(k, joints, -1)
        difference = plus - minus
        difference[:, :, 3:] = _wrap(difference[:, :, 3:])
        d_pose = np.swapaxes(difference / (2 * self.step), 1, 2)  # (k, pose, joint)
        return cast(Array, np.linalg.pinv(d_pose))  # pinv: a singular pose map gives a usable (least-norm) direction, not an error


def refine_coordinates(robot: Robot) -> Coordinates:
    """The coordinates a robot's poses are refined in: the tool pose for a Cartesian workspace, else the joints in :func:`joint_bounds`."""
    from wrenchcal.workspace import CartesianWorkspace

    workspace = getattr(robot, "workspace", None)
    if isinstance(workspace, CartesianWorkspace) and hasattr(robot, "inverse"):
        return PoseCoordinates(robot, workspace.whole)
    lower, upper = joint_bounds(robot)
    return JointCoordinates(lower, upper)


def refine_robot_design(
    robot: Robot,
    q_start: Array,
    block_function: BlockFunction,
    criterion: Criterion,
    *,
    settings: RefineSettings = RefineSettings(),
    progress: RefineProgress | None = None,
) -> RefineResult:
    """:func:`refine_design` with the robot's validity (:func:`pose_validity`), coordinates (:func:`refine_coordinates`) and same-pose tolerance."""
    return refine_design(
        q_start, block_function, criterion, pose_validity(robot), refine_coordinates(robot), same_pose_tolerance(robot), settings=settings, progress=progress
    )


def predicted_target_rms(blocks: Array, target: Array, sigma: Array) -> float:
    """Cramér–Rao RMS of the task quantity over the targets for the design ``blocks`` (n, 6, m): ``sqrt(tr(A M_w^-1))``.

    ``M_w = Σ J_iᵀ diag(σ)^-2 J_i`` with ``sigma`` (6,) the noise of one averaged
    reading per wrench axis (N, N·m) and ``A`` (m, m) the task weight on the same
    scaled parameters (:func:`wrenchcal.jacobian.position_task_weight`: m;
    ``orientation_task_weight``: rad). No prior: the bound the study reports.
    """
    weighted = blocks / np.asarray(sigma, dtype=float)[None, :, None]
    info = np.einsum("nri,nrj->ij", weighted, weighted)
    return math.sqrt(float(np.trace(np.linalg.solve(info, target))))


class TaskProblem(Protocol):
    """What :func:`refine_selection` reads of index I's or I_orient's criterion (:class:`wrenchcal.task_criterion.TaskCriterion`)."""

    @property
    def unit(self) -> str: ...  # noqa: E704

    @property
    def target(self) -> Array: ...  # noqa: E704

    @property
    def prior(self) -> Array: ...  # noqa: E704

    def rows(self, scaled: Array) -> Array: ...  # noqa: E704

    def predicted_rms(self, value: float) -> float: ...  # noqa: E704


@dataclass(frozen=True)
class SelectionRefinement:
    """A refined ``select`` design (:func:`refine_selection`): the search's result and the predicted error before and after.

    Attributes
    ----------
    result : RefineResult
    unit : str or None
        I and I_orient: the unit of the predicted error (``"mm"``, ``"deg"``); None for O1.
    final_indices : ObservabilityIndices
        O1–O5 of the refined design (its unweighted scaled blocks, as ``select``'s ``final_indices``).
    predicted_before, predicted_after : float or None
        I and I_orient: the predicted RMS tool error over the targets of the pool-only
        and of the refined design (``TaskCriterion.predicted_rms``: the identified
        part ``√φ`` and the floor no design changes), ``unit``.
    """

    result: RefineResult
    final_indices: ObservabilityIndices
    unit: str | None = None
    predicted_before: float | None = None
    predicted_after: float | None = None

    def comment(self) -> str:
        """The selection file's ``#`` line on the refinement."""
        line = self.result.message
        if self.unit is not None and self.predicted_before is not None and self.predicted_after is not None:
            line += f"; predicted RMS error {self.predicted_before:.4g} -> {self.predicted_after:.4g} {self.unit}"
        return line

    def as_dict(self, columns: tuple[str, ...], to_si: Array) -> dict[str, object]:
        """``select --json``'s ``refine`` object: :meth:`RefineResult.as_dict`, ``final_indices``, and for I / I_orient ``predicted_rms_<unit>`` before, after and their ratio."""
        document = self.result.as_dict(columns, to_si) | {"final_indices": self.final_indices.as_dict()}
        if self.unit is not None and self.predicted_before is not None and self.predicted_after is not None:
            document[f"predicted_rms_{self.unit}"] = {"before": self.predicted_before, "after": self.predicted_after, "ratio": self.predicted_before / self.predicted_after}
        return document


def refine_selection(
    robot: Robot,
    free: NDArray[np.intp],
    scale: Array,
    q_start: Array,
    index: str,
    task: TaskProblem | None = None,
    *,
    block_function: BlockFunction | None = None,
    settings: RefineSettings = RefineSettings(),
    progress: RefineProgress | None = None,
) -> SelectionRefinement:
    """``select --refine``: refine a DETMAX design of the robot's wrench blocks on the criterion it was chosen on.

    Parameters
    ----------
    robot : Robot
    free, scale : ndarray, shape (m,)
        The blocks' identifiable parameters and column scale (:class:`wrenchcal.jacobian.ScaledBlocks`).
    q_start : ndarray, shape (n, n_joints)
        The DETMAX design, SI.
    index : {"O1", "I", "I_orient"}
    task : TaskCriterion, optional
        I and I_orient (required there): DETMAX's criterion; the new poses' blocks
        go through its ``rows`` (noise weighting and prior whitening), its
        ``target`` and ``prior`` are kept.
    block_function : callable, optional
        The blocks DETMAX chose on, for any configurations, on ``free`` and
        ``scale``: default ``select``'s (:func:`wrench_block_function`); ``plan``'s
        are :func:`recording_block_function`.
    settings, progress
        As :func:`refine_design`.

    Raises
    ------
    InputError
        For an index that is not smooth (O2–O5).
    """
    from wrenchcal.observability import indices_of_jacobian

    check_refine_index(index)
    wrench_blocks = wrench_block_function(robot, free, scale) if block_function is None else block_function

    def final_indices(q: Array) -> ObservabilityIndices:
        return indices_of_jacobian(wrench_blocks(q).reshape(-1, len(free)), q.shape[0])

    if index == "O1":
        result = refine_robot_design(robot, q_start, wrench_blocks, Criterion("O1"), settings=settings, progress=progress)
        return SelectionRefinement(result, final_indices(result.q))
    if task is None:
        raise ValueError(f"refine_selection: index {index} needs its task criterion")
    result = refine_robot_design(
        robot, q_start, lambda q: task.rows(wrench_blocks(q)), Criterion(index, task.target, task.prior), settings=settings, progress=progress
    )
    return SelectionRefinement(result, final_indices(result.q), task.unit, task.predicted_rms(result.value_start), task.predicted_rms(result.value))

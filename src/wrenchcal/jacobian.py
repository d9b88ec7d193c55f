"""The identification Jacobian of the wrench (paper Eqs. 23–24) and its uses.

For ``n`` configurations the robot's ``∂wrench/∂p`` blocks ``J_i`` (6 × P) stack
into the identification Jacobian ``J`` (6n × P), rows ordered configuration by
configuration, ``[Fx, Fy, Fz, Tx, Ty, Tz]`` within each (Eq. 23–24). This module
builds it over a pool in bounded memory, turns it into the column-scaled blocks
that the observability indices and DETMAX work on, and wraps a robot and a set
of calibration configurations as the prediction function of
:func:`wrenchcal.identify.identify`.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Final

import numpy as np
from numpy.typing import NDArray

from wrenchcal.identifiability import REASON_REDUNDANT, IdentifiabilityResult, identifiable_parameters
from wrenchcal.identify import Prediction
from wrenchcal.robots.base import Robot
from wrenchcal.scaling import column_norms, pool_block_scale

if TYPE_CHECKING:
    from wrenchcal.workspace import ConfigurationPool

Array = NDArray[np.float64]
Progress = Callable[[int, int], None]


def pool_wrench_jacobian(robot: Robot, q: Array, p: Array, chunk: int = 10000, progress: Progress | None = None) -> Array:
    """``∂wrench/∂p`` of every configuration of a pool, shape ``(N, 6, P)``.

    Raises
    ------
    ValueError
        If a configuration is not assembled at ``p``.
    """
    out = np.empty((q.shape[0], 6, len(robot.params)))
    for start in range(0, q.shape[0], chunk):
        assembled, d_wrench = robot.wrench_jacobians(q[start : start + chunk], p)
        if not np.all(assembled):
            raise ValueError("pool holds configurations that cannot be assembled")
        out[start : start + chunk] = d_wrench
        if progress is not None:
            progress(min(start + chunk, q.shape[0]), q.shape[0])
    return out


@dataclass(frozen=True)
class ScaledBlocks:
    """Column-scaled Jacobian blocks of a pool, restricted to the identifiable parameters.

    Attributes
    ----------
    blocks : ndarray, shape (N, 6, m)
        ``J_i[:, free] / scale`` for each configuration of the pool.
    free : ndarray of int, shape (m,)
        Indices of the identifiable parameters.
    scale : ndarray, shape (m,)
        Per-column scale: the RMS over the pool of each column's block norm,
        ``sqrt(Σ_i ‖J_i[:, j]‖² / N)`` (Eq. 27's ``D_j`` of the pool divided by
        ``√N``), so that a scaled block has columns of unit RMS norm and a design
        of ``n`` typical configurations has scaled columns of norm about ``√n``.
    """

    blocks: Array
    free: NDArray[np.intp]
    scale: Array


def scaled_blocks(jacobian: Array, free: NDArray[np.intp]) -> ScaledBlocks:
    """Scale the pool's blocks ``(N, 6, P)`` on the identifiable columns ``free``.

    The scale is fixed by the pool, not by the chosen subset, so that the
    observability index of every candidate design is measured in the same units
    (DETMAX compares designs; Eq. 27 is applied again, on the chosen rows, by the
    identification itself).
    """
    sub = jacobian[:, :, free]
    scale = pool_block_scale(sub)
    if np.any(scale <= 0.0):
        raise ValueError("an identifiable parameter has a zero column over the pool")
    return ScaledBlocks(sub / scale, np.asarray(free, dtype=np.intp), scale)


def chunked_scaled_blocks(
    jacobian_of: Callable[[Array], Array], q: Array, free: NDArray[np.intp], chunk: int = 10_000, dtype: type[np.floating] = np.float32
) -> ScaledBlocks:
    """:func:`scaled_blocks` of ``jacobian_of(q)`` in bounded memory: the Jacobian a chunk of configurations at a time.

    Parameters
    ----------
    jacobian_of : callable
        ``jacobian_of(q_part)`` is the Jacobian of configurations ``q_part`` ``(c, n_joints)``,
        shape ``(c, 6, P)``, each configuration's block independent of the others'.
    q : ndarray, shape (N, n_joints)
        The pool, SI.
    free : ndarray of int, shape (m,)
        The columns to keep.
    chunk : int, optional
        Configurations at a time (the temporary memory is about ``chunk * 6 * P`` float64).
    dtype : numpy floating type, optional
        Of the blocks (float32 halves their memory; DETMAX computes in float64 on their values).

    Returns
    -------
    ScaledBlocks
        Blocks ``(N, 6, m)`` of ``dtype``: the unscaled columns are kept in ``dtype`` during
        the pass and divided by the pool's scale at its end (in float64, rounded to
        ``dtype`` again), as :func:`analyse_large_pool` does; ``scale`` ``(m,)`` is
        :func:`wrenchcal.scaling.pool_block_scale` of the float64 columns.

    Raises
    ------
    ValueError
        If a kept column is zero over the pool.
    """
    size, columns = q.shape[0], np.asarray(free, dtype=np.intp)
    blocks = np.empty((size, 6, columns.shape[0]), dtype=dtype)
    squares = np.zeros(columns.shape[0])
    for start in range(0, size, chunk):
        part = jacobian_of(q[start : start + chunk])[:, :, columns]
        flat = part.reshape(-1, columns.shape[0])
        squares += np.einsum("ij,ij->j", flat, flat)
        blocks[start : start + chunk] = part
    scale = np.sqrt(squares / size)
    if np.any(scale <= 0.0):
        raise ValueError("an identifiable parameter has a zero column over the pool")
    for start in range(0, size, chunk):
        blocks[start : start + chunk] = blocks[start : start + chunk].astype(np.float64) / scale
    return ScaledBlocks(blocks, columns, scale)


def noise_weighted_blocks(blocks: ScaledBlocks, sigma: Array) -> ScaledBlocks:
    """The blocks on noise-weighted rows: each wrench row divided by its axis' noise, then the columns rescaled.

    The rows of every block ``J_i[:, free]`` are divided by ``sigma`` and the
    columns scaled again over the pool as :func:`scaled_blocks` does, so that
    ``Σ B_iᵀ B_i`` is the Fisher information ``Σ J_iᵀ W J_i``, ``W = diag(σ⁻²)``,
    in the new column scale (a common factor on ``sigma`` changes nothing).
    A task weight built on the result (:func:`position_task_weight`) uses the
    same columns, so ``tr(A M⁻¹)`` is the Cramér–Rao mean square error of the
    task over its targets.

    Parameters
    ----------
    blocks : ScaledBlocks
        The pool's blocks on unweighted rows (N, 6, m).
    sigma : ndarray, shape (6,)
        Noise of one reading per axis ``[Fx … Tz]``, N and N·m; all > 0.

    Returns
    -------
    ScaledBlocks
        Same ``free``; ``scale`` (m,) in the units of the weighted rows.

    Raises
    ------
    ValueError
        If an entry of ``sigma`` is not finite and > 0.
    """
    sigma = np.asarray(sigma, dtype=float)
    if sigma.shape != (blocks.blocks.shape[1],) or not np.all(np.isfinite(sigma) & (sigma > 0)):
        raise ValueError(f"sigma must hold {blocks.blocks.shape[1]} finite noise levels > 0, got {sigma}")
    weighted = blocks.blocks * (blocks.scale[None, :] / sigma[:, None])  # J_i[:, free] / σ, one copy of the pool
    scale = pool_block_scale(weighted)
    weighted /= scale
    return ScaledBlocks(weighted, blocks.free, scale)


class _TriangularFactor:
    """The ``P x P`` factor ``R`` (``R^T R = J^T J``) of a Jacobian ``J`` whose rows come chunk by chunk.

    Each chunk ``B`` updates ``R <- qr([R; B])`` (Householder QR, LAPACK ``dgeqrf``:
    backward stable column by column, as a QR of the whole stacked ``J``), on the
    columns not zero in every row so far only: a column zero in every row of ``J``
    is a zero column of ``R``, and the QR of the others does not depend on it.
    The MedRUE's wrench Jacobian has 12 such columns of 49 (the base position,
    heading and tool frame: "no effect"), which makes each update about 0.6 of
    the work.  A chunk is taken as the robot returns it, parameter-major, which
    is already LAPACK's column-major layout (the order of rows changes ``R`` only
    by rounding: ``R^T R`` is that of the rows in any order).
    """

    def __init__(self, params: int) -> None:
        self.params = params
        self.columns = np.zeros(0, dtype=np.intp)  # the columns nonzero so far, increasing
        self.r = np.zeros((0, 0))  # the factor on those columns

    def add(self, jac: Array) -> None:
        """Stack the rows of ``jac`` (n, 6, P): any layout; parameter-major is copied fastest."""
        rows = jac.transpose(2, 1, 0).reshape(self.params, -1)  # (P, 6n): a view for parameter-major blocks
        nonzero = np.flatnonzero(np.any(rows != 0.0, axis=1))
        columns = np.union1d(self.columns, nonzero).astype(np.intp)
        if columns.shape[0] == 0:  # every column zero so far: R stays empty
            return
        kept = self.r.shape[0]
        stacked = np.zeros((kept + rows.shape[1], columns.shape[0]), order="F")
        stacked[:kept, np.searchsorted(columns, self.columns)] = self.r
        stacked[kept:] = rows[columns].T
        from scipy.linalg import lapack  # here: importing scipy.linalg costs every command about 0.1 s and 30 MB

        factored, _, _, info = lapack.dgeqrf(stacked, overwrite_a=True)
        if info != 0:
            raise ValueError(f"LAPACK dgeqrf failed (info {info})")
        size = min(factored.shape)
        self.r = np.triu(factored[:size])
        self.columns = columns

    def factor(self) -> Array:
        """``R`` on all ``P`` columns, shape ``(k, P)`` with ``k <= P`` (zero columns where ``J``'s are zero)."""
        out = np.zeros((self.r.shape[0], self.params))
        out[:, self.columns] = self.r
        return out if out.shape[0] else np.zeros((1, self.params))


class _Background:
    """Runs one task at a time in a second thread, in the order given, or inline when ``enabled`` is False.

    :meth:`run` waits for the previous task before it starts the next one, so
    the tasks run one after the other exactly as inline (the same results, bit
    for bit), while the caller's own work overlaps the task in flight.  Used as
    a context manager, it waits for the last task on exit and re-raises its
    exception.
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._executor: ThreadPoolExecutor | None = None
        self._pending: Future[None] | None = None

    def __enter__(self) -> _Background:
        if self.enabled:
            self._executor = ThreadPoolExecutor(1)
        return self

    def run(self, task: Callable[[Array], None], argument: Array) -> None:
        """Wait for the previous task (re-raising its exception), then start ``task(argument)``."""
        if self._executor is None:
            task(argument)
            return
        self._wait()
        self._pending = self._executor.submit(task, argument)

    def _wait(self) -> None:
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def __exit__(self, *exc_info: object) -> None:
        try:
            if exc_info[0] is None:
                self._wait()
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True, cancel_futures=True)


LARGE_POOL: Final[int] = 200_000
"""Pools of more configurations are analysed in bounded memory by :func:`analyse_large_pool`
(float32 blocks): a float64 Jacobian of 10⁶ MedRUE configurations alone is 2.4 GB."""


def analyse_pool(robot: Robot, whole: ConfigurationPool, progress: Progress | None = None) -> tuple[IdentifiabilityResult, ScaledBlocks]:
    """Identifiable parameters of the wrench Jacobian over Ω at nominal, and the scaled blocks for DETMAX.

    :func:`wrenchcal.cache.analyse_pool` is the same, kept in the cache.  A pool of
    more than :data:`LARGE_POOL` configurations goes through :func:`analyse_large_pool`.

    Parameters
    ----------
    robot : Robot
    whole : ConfigurationPool
        Ω, ``q`` of shape (N, n_joints), SI.
    progress : callable(done, total), optional
        Called as the Jacobian's chunks are done.

    Returns
    -------
    IdentifiabilityResult
        Of the ``(6N, P)`` Jacobian, with the robot's tie rules (:func:`robot_identifiability`).
    ScaledBlocks
        The ``(N, 6, m)`` blocks on the identifiable parameters.
    """
    if whole.q.shape[0] > LARGE_POOL:
        return analyse_large_pool(robot, whole.q, progress=progress)
    jacobian = pool_wrench_jacobian(robot, whole.q, robot.params.nominal, progress=progress)
    ident = robot_identifiability(robot, jacobian.reshape(-1, jacobian.shape[2]), robot.params.names)
    return ident, scaled_blocks(jacobian, np.asarray(ident.identifiable, dtype=np.intp))


#: Configurations of the probe with which :func:`analyse_large_pool` guesses the identifiable set
#: before its pass over the pool (evenly spaced in it).
PROBE_CONFIGURATIONS: Final[int] = 20_000


def analyse_large_pool(
    robot: Robot, q: Array, chunk: int = 10_000, dtype: type[np.floating] = np.float32, progress: Progress | None = None
) -> tuple[IdentifiabilityResult, ScaledBlocks]:
    """:func:`analyse_pool` in bounded memory: one pass over the Jacobian, chunk by chunk (two in rare cases).

    The identifiability analysis depends on the Jacobian only through ``J^T J =
    R^T R`` (it starts with the same QR itself; column norms, singular values and
    condition numbers are those of ``J``), so it runs on the ``P x P`` triangular
    factor ``R``, accumulated chunk by chunk (``R <- qr([R; J_chunk])``) with the
    column sums of squares.  The blocks keep only the identifiable columns, scaled
    by the pool's ``D_j / sqrt(N)``, which are known only after the whole pool: so
    the identifiable set is first guessed from a probe of
    :data:`PROBE_CONFIGURATIONS` configurations, and the pass keeps those columns
    unscaled in ``dtype`` and scales them at the end (in float64, rounded to
    ``dtype`` again: at most one more rounding than scaling first).  The probe is
    every ``N // PROBE_CONFIGURATIONS``-th configuration, so that a pool given in
    some order is sampled over its whole range.  The pass also keeps the columns
    the probe eliminated as redundant (:func:`_columns_to_keep`): which of two
    nearly equivalent columns is removed can differ between the probe and the
    pool (the UR5e's ``dalpha6`` and ``gammaS`` on a pool of 10⁶), and the pool's
    set is then still among the kept columns, which are compacted in place at the
    end.  Only where the pool keeps a column the probe saw as having no effect (a
    parameter at the rank threshold), or one the pass did not keep, does a second
    pass compute the Jacobian again for the right columns.
    The analysis is the pool's in either case.  Memory: the blocks, ``N x 6 x k``
    of ``dtype`` for the ``k <= 1.5 m`` kept columns while the pass runs and
    ``N x 6 x m`` after it (float32 halves it; DETMAX computes in float64 on these
    values), plus two chunks.  Time: one Jacobian evaluation of the pool and the probe's;
    where :func:`wrenchcal.design.pass_threads` allows a second thread, each chunk's
    QR update runs in it while the next chunk's Jacobian is evaluated (the updates
    run in the same order: the same ``R``, bit for bit).

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (N, n_joints)
        Ω's configurations, SI.
    chunk : int
        Configurations per Jacobian evaluation.
    dtype : numpy floating type
        Of the returned blocks.
    progress : callable(done, total), optional
        Called after each chunk (``total = N``; ``2 N`` once a second pass is needed).

    Raises
    ------
    ValueError
        If a configuration is not assembled at nominal, or an identifiable column is zero.
    """
    from wrenchcal.design import pass_threads  # here: the other users of this module need no DETMAX

    size, params = q.shape[0], len(robot.params)
    nominal = robot.params.nominal

    def chunks(rows: Array = q):
        for start in range(0, rows.shape[0], chunk):
            assembled, d_wrench = robot.wrench_jacobians(rows[start : start + chunk], nominal)
            if not np.all(assembled):
                raise ValueError("pool holds configurations that cannot be assembled")
            yield start, d_wrench

    probe = _TriangularFactor(params)
    for _, jac in chunks(q[:: max(1, size // PROBE_CONFIGURATIONS)][:PROBE_CONFIGURATIONS]):  # spread over a pool given in order too
        probe.add(jac)
    kept = _columns_to_keep(robot_identifiability(robot, probe.factor(), robot.params.names))

    triangular = _TriangularFactor(params)
    squares = np.zeros(params)

    def accumulate(jac: Array) -> None:
        flat = jac.reshape(-1, params)
        triangular.add(jac)
        squares[:] += np.einsum("ij,ij->j", flat, flat)

    buffer = np.empty(size * 6 * kept.shape[0], dtype=dtype)
    blocks = buffer.reshape(size, 6, kept.shape[0])
    with _Background(pass_threads(None, size) > 1) as background:
        for start, jac in chunks():
            background.run(accumulate, jac)  # the QR update of chunk k runs while chunk k + 1 is evaluated
            blocks[start : start + chunk] = jac[:, :, kept]
            if progress is not None:
                progress(min(start + chunk, size), size)
    del blocks
    ident = robot_identifiability(robot, triangular.factor(), robot.params.names)
    free = np.asarray(ident.identifiable, dtype=np.intp)
    scale = np.sqrt(squares[free] / size)  # scaling.pool_block_scale of the free columns
    if np.any(scale <= 0.0):
        raise ValueError("an identifiable parameter has a zero column over the pool")
    if np.all(np.isin(free, kept)):
        _compact_and_scale(buffer, size, np.searchsorted(kept, free), scale, chunk)
        if free.shape[0] < kept.shape[0]:
            buffer.resize(size * 6 * free.shape[0], refcheck=False)  # gives the tail back (realloc): no view of it is left
        return ident, ScaledBlocks(buffer[: size * 6 * free.shape[0]].reshape(size, 6, free.shape[0]), free, scale)
    del buffer  # the probe missed: the pool's own columns, from a second pass
    blocks = np.empty((size, 6, free.shape[0]), dtype=dtype)
    for start, jac in chunks():
        blocks[start : start + chunk] = jac[:, :, free] / scale
        if progress is not None:
            progress(size + min(start + chunk, size), 2 * size)
    return ident, ScaledBlocks(blocks, free, scale)


def position_task_weight(robot: Robot, q: Array, blocks: ScaledBlocks, chunk: int = 8192) -> Array:
    """Index I's weight ``A``: the mean of ``P^T P`` over the target configurations ``q``, in the blocks' scaled parameters.

    ``P`` (3 x m) is the TCP position Jacobian with respect to the identifiable
    parameters ``blocks.free`` at nominal, its columns divided by ``blocks.scale``,
    so that ``tr(A (M + Pi)^-1)`` with ``M`` from the scaled blocks is the mean
    predicted TCP position variance over the targets (up to the common noise
    variance of the wrench rows), m². Entries of ``blocks.free`` past the robot's
    parameters (a plan's sensor bias, :func:`wrenchcal.cache.recording_blocks`)
    do not move the TCP: zero columns.

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (T, n_joints)
        Target configurations, SI, valid at nominal.
    blocks : ScaledBlocks
    chunk : int
        Configurations per Jacobian evaluation.

    Returns
    -------
    ndarray, shape (m, m)
    """
    return _task_weight(lambda part: robot.jacobians(part, robot.params.nominal).d_position, q, blocks, chunk)


def orientation_task_weight(robot: Robot, q: Array, blocks: ScaledBlocks, chunk: int = 8192) -> Array:
    """Index I_orient's weight ``A``: the mean of ``W^T W`` over the targets ``q``, ``W`` the TCP's angular Jacobian.

    As :func:`position_task_weight` with ``W`` (3 x m), the tool's angular
    Jacobian with respect to ``blocks.free`` at nominal
    (:func:`wrenchcal.arm_study.tool_angular_jacobian`, base frame), columns
    divided by ``blocks.scale``: ``tr(A (M + Pi)^-1)`` is then the mean predicted
    TCP orientation variance, rad².

    Raises
    ------
    ValueError
        If the robot is not a serial arm (the MedRUE's tool orientation is not
        modelled this way).
    """
    from wrenchcal.tool_orientation import tool_angular_jacobian
    from wrenchcal.robots.base import GravityRobot

    if not isinstance(robot, GravityRobot):
        raise ValueError(f"{robot.name}: the TCP orientation Jacobian needs a serial arm")
    arm = robot
    return _task_weight(lambda part: tool_angular_jacobian(arm, part, arm.params.nominal), q, blocks, chunk)


def _task_weight(task_jacobian: Callable[[Array], Array], q: Array, blocks: ScaledBlocks, chunk: int) -> Array:
    """Mean over ``q`` of ``K^T K``, ``K = task_jacobian(q)[:, :, free] / scale`` (3 x m); free entries past its P columns are zero."""
    free = blocks.free
    weight = np.zeros((free.shape[0], free.shape[0]))
    for start in range(0, q.shape[0], chunk):
        full = task_jacobian(q[start : start + chunk])
        inside = free < full.shape[2]
        task = np.zeros((full.shape[0], full.shape[1], free.shape[0]))
        task[:, :, inside] = full[:, :, free[inside]] / blocks.scale[inside]
        weight += np.einsum("nik,nil->kl", task, task)
    return weight / q.shape[0]


def wrench_predictor(robot: Robot, q: Array) -> Callable[[Array], Prediction]:
    """The prediction function of :func:`wrenchcal.identify.identify` for the wrench at ``q``.

    ``predict(p)`` returns the stacked wrenches ``(6n,)`` and ``J`` ``(6n, P)``;
    ``valid`` is False where a five-bar of the model with ``p`` cannot close at
    one of the configurations.
    """

    def predict(p: Array) -> Prediction:
        result = robot.jacobians(q, p)
        valid = bool(np.all(result.forward.assembled))
        return Prediction(result.forward.wrench.reshape(-1), result.d_wrench.reshape(-1, len(robot.params)), valid)

    return predict


def _columns_to_keep(probe: IdentifiabilityResult) -> NDArray[np.intp]:
    """The columns :func:`analyse_large_pool`'s pass keeps: the probe's identifiable ones and those it removed as redundant.

    A column the probe removed as redundant may be the one the pool keeps (two
    nearly equivalent removals, decided by a condition number that moves with
    the sample); a column it found zero almost never is.  The redundant ones are
    kept up to half as many again as the identifiable ones (the blocks' memory
    grows by at most half during the pass), the last removed first: the later a
    removal, the closer its call.
    """
    identifiable = list(probe.identifiable)
    redundant = [e.index for e in reversed(probe.eliminated) if e.reason == REASON_REDUNDANT]
    return np.asarray(sorted(identifiable + redundant[: len(identifiable) // 2]), dtype=np.intp)


def _compact_and_scale(buffer: NDArray[np.floating], size: int, position: NDArray[np.intp], scale: Array, chunk: int) -> None:
    """Overwrite ``buffer``'s first ``size * 6 * m`` values with the blocks of columns ``position``, divided by ``scale``.

    Parameters
    ----------
    buffer : ndarray, shape (size * 6 * k,)
        The pass's unscaled blocks ``(size, 6, k)``, C order; on return it starts
        with the ``(size, 6, m)`` scaled blocks, C order.
    size : int
        Configurations.
    position : ndarray of int, shape (m,)
        Of the ``k`` kept columns, those to keep, increasing.
    scale : ndarray, shape (m,)
        Their ``D_j / sqrt(N)``.
    chunk : int
        Configurations at a time.

    Each chunk of the ``(size, 6, m)`` result is written at or before the start of
    the ``k`` columns it is read from (``m <= k``), so never over a chunk not yet
    read; each value is divided in float64 and rounded to ``buffer``'s type again.
    """
    columns, kept = position.shape[0], buffer.shape[0] // (6 * max(size, 1))
    for start in range(0, size, chunk):
        stop = min(start + chunk, size)
        values = buffer[start * 6 * kept : stop * 6 * kept].reshape(-1, 6, kept)[:, :, position].astype(np.float64) / scale
        buffer[start * 6 * columns : stop * 6 * columns] = values.reshape(-1)


def tie_groups(robot: Robot, names: tuple[str, ...]) -> tuple[str, ...] | None:
    """The ``groups`` of :func:`identifiability_with_ties` for ``robot``'s columns ``names`` (biases: force, torque), or None."""
    if not robot.tie_by_strength:
        return None
    kinds = dict(zip(robot.params.names, robot.params.kinds))
    return tuple(kinds.get(name, name[:6]) for name in names)


def robot_identifiability(robot: Robot, jacobian: Array, names: tuple[str, ...]) -> IdentifiabilityResult:
    """:func:`identifiability_with_ties` with ``robot``'s own tie rules (``tie_preference``, :func:`tie_groups`).

    ``names`` are the Jacobian's columns: robot parameters, then any extra columns (the biases).
    """
    return identifiability_with_ties(jacobian, names, robot.tie_preference, tie_groups(robot, names))


def identifiability_with_ties(
    jacobian: Array, names: tuple[str, ...], eliminate_first: tuple[str, ...] = (), groups: tuple[str, ...] | None = None
) -> IdentifiabilityResult:
    """:func:`~wrenchcal.identifiability.identifiable_parameters` with a choice on exact ties.

    The analysis is the paper's (§4.1), from the Jacobian alone; only where two
    removals are exactly equivalent (an exact redundancy such as the lever arm
    ``p_G − p_S``) does ``eliminate_first`` say which parameter to keep at its
    nominal value: those columns are placed last, and the tie rule removes the last
    tied column. Indices and names in the result refer to the original order.

    Parameters
    ----------
    jacobian : ndarray, shape (rows, P)
    names : tuple of str, length P
    eliminate_first : tuple of str
        Parameters to eliminate on exact ties, first listed first.
    groups : tuple of str, length P, optional
        The unit of every column (e.g. the parameter kinds). Where given, an exact
        tie between columns of one unit keeps the column the wrench sees best: the
        other columns of the group are placed in order of decreasing norm (in
        factors of 2, so that round-off never reorders equal columns). Two error
        rotations about axes that differ only by a heading (a URDF origin written
        ``rpy="-1.5708 0 0"``: a near-vertical axis and a horizontal one) are such
        a tie; keeping the weaker one, seen through a 3.7e-6 rad tilt, would write
        a small tilt as a huge heading rotation.
    """
    last = [names.index(name) for name in reversed(eliminate_first) if name in names]
    order = [k for k in range(len(names)) if k not in last] + last
    if groups is not None:
        with np.errstate(divide="ignore"):
            strength = np.floor(np.log2(column_norms(np.asarray(jacobian, dtype=float))))  # Eq. 27's D_j
        head = order[: len(order) - len(last)]
        for group in sorted(set(groups)):
            slots = [i for i, k in enumerate(head) if groups[k] == group]
            members = sorted((head[i] for i in slots), key=lambda k: -strength[k])  # stable: equal strength keeps file order
            for i, k in zip(slots, members):
                head[i] = k
        order = head + last
    result = identifiable_parameters(jacobian[:, order], [names[k] for k in order])
    keep = sorted(order[k] for k in result.identifiable)
    return dataclasses.replace(
        result,
        identifiable=tuple(keep),
        identifiable_names=tuple(names[k] for k in keep),
        eliminated=tuple(dataclasses.replace(e, index=order[e.index]) for e in result.eliminated),
        scale=result.scale[np.argsort(order)],
    )

r"""Choice of calibration configurations by DETMAX (paper §4.1, Mitchell 1974).

Problem
-------
A pool of ``N`` candidate configurations is given by their column-scaled
Jacobian blocks :math:`J_i` (``r x m``: ``r = 6`` wrench rows, ``m``
identifiable parameters; paper Eqs. 24 and 27).  A design :math:`D` of ``n``
distinct candidates has the stacked Jacobian of paper Eq. 23 and the
information matrix

.. math::  M(D) = \sum_{i \in D} J_i^T J_i \qquad (m \times m),

whose eigenvalues are the squared singular values :math:`\sigma_k^2` of the
stacked Jacobian.  :func:`select_configurations` maximises one observability
index of :mod:`wrenchcal.observability` over designs of size ``n``:
:math:`O_1 = \exp(\log\det M / 2m)/\sqrt{n}` (paper Eq. 25, D-optimality) or
one of :math:`O_2 \dots O_5`, functions of the extreme or of all eigenvalues.

Algorithm (DETMAX)
------------------
*Start*: greedy forward selection (default) or a random design.  The greedy
start adds, one at a time, the candidate that most increases
:math:`\log\det(R + M)`, with the tiny diagonal ridge
:math:`R = \texttt{ridge}\cdot\mathrm{diag}(M_{\text{pool}})/N` so that the
first, rank-deficient steps are defined (a diagonal ridge keeps the choice
invariant to column scaling).  It is used for every index: the spectral
indices are flat (zero) until the design has full rank, and from random
starts DETMAX on O2-O4 often stalls in poor local optima.
Because :math:`\log\det(I + J_i (R + M)^{-1} J_i^T)` can only decrease as the
design grows, the gains of earlier steps are upper bounds of the current ones
("lazy greedy"); each step is the exact argmax of the gains, screened by the
bounds of the next section.  The greedy order depends on the blocks and the
ridge alone (:func:`greedy_order`), so a caller may keep it and pass it back
as ``start_indices``: the same start, and the same result, without its cost.

*Excursions*: from the current design of size ``n``, an excursion of length
``k`` adds the ``k`` best candidates one at a time (each maximising the index
of the enlarged design), then removes the ``k`` worst points one at a time
(each removal maximising the index of the reduced design), or removes first
and adds afterwards.  The resulting ``n``-design is accepted only when its
index, recomputed from scratch, exceeds the current one by the relative
margin ``min_improvement``; otherwise the design and all state are restored.
Both directions are tried for ``k = 1``; after a failure of both, ``k`` grows
by one, after a success it returns to 1, and the search stops when both
directions fail at ``k = max_excursion`` (or after ``max_iterations``
excursions).  A candidate already in the design is never added again, so the
design always has ``n`` distinct configurations, and the final design is
never worse than the start.

O1: determinant lemma and bound screening
-----------------------------------------
For ``M`` positive definite and :math:`Q_i = J_i M^{-1} J_i^T` (``r x r``),

.. math::

    \det(M \pm J_i^T J_i) = \det M \cdot \det(I_r \pm Q_i),

so the best addition maximises the gain :math:`g_i = \log\det(I + Q_i)` and the
best removal maximises :math:`\log\det(I - Q_i)`.  Removals need the ``n``
design points only; their :math:`Q_j` come from the Cholesky factor of ``M``
(re-factorised at every step, :math:`m^3/3` flops, so nothing drifts).

An addition is the exact argmax of :math:`g_i` over the pool, found with upper
bounds so that few gains are computed (:class:`_GainBounds`):

* every candidate keeps a bound :math:`b_i \ge g_i(M_i)` from the design
  :math:`M_i` at which it was last bounded, with a *level* stamp.  An addition
  only shrinks every :math:`Q_i`; the removal of ``a`` gives
  :math:`M - J_a^T J_a \succeq (1 - \lambda_{\max}(Q_a)) M`, so a running level
  :math:`L = \sum \log(1 - \lambda_{\max}(Q_a))` gives :math:`M \succeq
  e^{L - L_i} M_i`, :math:`Q_i(M) \preceq s\,Q_i(M_i)` with :math:`s =
  e^{L_i - L} \ge 1`, and :math:`\log(1 + s x) \le s \log(1 + x)` gives
  :math:`g_i(M) \le s\, b_i` with no pass over the pool.  A rejected
  excursion restores the bounds it changed, exactly;
* the best few bounds are evaluated exactly (``screen_batch``), then every
  candidate whose bound beats the best exact gain: first tightened by
  Hadamard's inequality :math:`g_i \le \sum_a \log(1 + (Q_i)_{aa})` (a third
  of an exact gain's cost), then evaluated exactly if still above;
* when more than ``flush_fraction * N`` candidates are above, one pass over
  the pool re-bounds all of them: Hadamard's bound, or, while it is loose (the
  ridge-dominated first greedy steps, where :math:`Q_i` is large), the log-det
  itself.  Passes run in float32 (half the memory traffic) with rigorous error
  margins: with :math:`X = J_i W^T` (``M^{-1} = W^T W``) and its float32 value
  :math:`X'`, :math:`\|X - X'\|_F \le D = \gamma_{m+2} \|J_i\|_F \|W\|_F`
  (Higham's dot-product bound, inputs rounded to float32); Hadamard's terms use
  :math:`(Q_i)_{aa} \le (\|x'_a\| + e_a)^2`, the log-det
  :math:`g_i \le \log\det(I + X'X'^T) + 2\sqrt{r} D + D^2` (concavity of
  log det, and :math:`\|(I + X'X'^T)^{-1/2} X'\|_F^2 \le r`).

Every gain that decides a choice is computed in float64 from scratch
(:math:`Q_i` from the Cholesky factor of ``M``), so each addition is the same
argmax as with all :math:`Q_i` kept exactly; only ties closer than rounding can
be broken differently.  A float32 ``blocks`` array is used as it is (half the
memory of a large pool), every computation in float64 on its values.

O2-O5: screening with eigenvalue bounds
---------------------------------------
These indices are not smooth, so each addition and removal is decided by
branch and bound, exactly.  Let :math:`M = V \Lambda V^T` (ascending
:math:`\lambda_1 \le \dots \le \lambda_m`, computed once per step),
:math:`A_i = J_i^T J_i` (PSD, rank :math:`\le r`), :math:`c_{ik} = \|J_i
v_k\|^2`, and :math:`\lambda'_1 \le \dots \le \lambda'_m` the eigenvalues of
:math:`M + s A_i` (``s = +1`` addition, ``-1`` removal).

* (B1) Weyl monotonicity and interlacing for a PSD update of rank
  :math:`\le r`: :math:`\lambda_k \le \lambda'_k \le \lambda_{k+r}` for an
  addition, :math:`\lambda_{k-r} \le \lambda'_k \le \lambda_k` for a removal.
* (B2) Rayleigh-Ritz and Schur-Horn: the diagonal of :math:`V^T (M + s A_i) V`
  is :math:`d_{ik} = \lambda_k + s\,c_{ik}`.  Hence :math:`\lambda'_1 \le
  \min_k d_{ik}`, :math:`\lambda'_m \ge \max_k d_{ik}` (any subset of ``k``
  gives a valid bound), and, because the eigenvalues majorise the diagonal,
  :math:`\sum_k g(\lambda'_k) \ge \sum_k g(d_{ik})` for the convex
  :math:`g(x) = x^{-1/2}` (Karamata).

The bounds use the ``s = screen_subspace`` smallest eigenvectors and the
largest one for O2-O4, all ``m`` for O5:

* :math:`u_i = \min(\min_{k \le s} d_{ik}, \lambda_{r+1}) \ge \lambda'_1`
  (addition; a removal has no :math:`\lambda_{r+1}` term),
* :math:`\ell_i = \max(d_{im}, \max_{k \le s} d_{ik}) \le \lambda'_m`
  (a removal adds :math:`\lambda_{m-r}` to the max),
* :math:`O_2 \le \sqrt{u_i/\ell_i}`, :math:`O_3 \le \sqrt{u_i}`,
  :math:`O_4 \le u_i/\sqrt{\ell_i}`,
  :math:`O_5 \le 1/\sum_{k=1}^m g(d_{ik})` (0 if some :math:`d_{ik} \le 0`).

Candidates are confirmed exactly (``eigvalsh`` of the ``m x m`` matrix
:math:`M + s A_i`) in decreasing order of their bound, in batches growing by
``screen_growth``, until the best exact value reaches the largest bound not
yet evaluated: the choice is the brute-force argmax.

Informative rows
----------------
A gravity wrench has :math:`F \cdot T = 0` whatever the parameters (the torque
of the weight about the sensor is perpendicular to it), so :math:`[T; F]^T J_i
= 0`: every block has rank 5 of 6.  Before anything else, each float64 block
is replaced by its 5 informative rows, :math:`H_i J_i` without its last row,
where the Householder reflection :math:`H_i` maps the block's left null vector
(one step of inverse iteration on :math:`J_i J_i^T`) onto the last row.
:math:`H_i` is orthogonal, so :math:`J_i^T J_i`, every index, bound and choice
are those of the full blocks, to rounding, with a sixth less arithmetic (the
O1 selection on the MedRUE's 40,000-pose pool: about 1.3x faster).  The
reduction is used only where every block's dropped row is below
:data:`NULL_ROW_TOLERANCE` of its norm; other blocks (a sensor-bias column,
random test blocks) are used as they are, and so is a float32 pool (a large
one: a reduced copy would add five sixths of its memory).

Scaling of the blocks
---------------------
O1 is invariant to a fixed column scaling of all blocks
(:math:`\det(DMD) = \det(D)^2\det M`, and the greedy start's ridge is
diagonal), so its choice does not depend on the units; O2-O5 do depend on
it, so the caller must scale every block by one common ``diag(D)^{-1}``,
normally the Eq. 27 scales of the whole pool
(:func:`wrenchcal.scaling.column_scale` of ``blocks.reshape(-1, m)``,
possibly divided by ``sqrt(N)``: :func:`wrenchcal.scaling.pool_block_scale`).  A common factor on all blocks changes no
choice, only the values of O1 and O3-O5.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Final, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wrenchcal.observability import INDEX_NAMES, ObservabilityIndices, indices_of_jacobian

__all__ = [
    "DESIGN_INDEX_NAMES",
    "INDEX_I",
    "INDEX_I_ORIENT",
    "TASK_INDEX_NAMES",
    "START_GREEDY",
    "START_RANDOM",
    "STOP_MAX_EXCURSION",
    "STOP_MAX_ITERATIONS",
    "DetmaxSettings",
    "SelectionResult",
    "greedy_order",
    "informative_rows",
    "select_configurations",
]

INDEX_I: Final[str] = "I"
"""The task-oriented index: ``phi = tr(A (M + Pi)^-1)`` minimised (see :func:`select_configurations`)."""

INDEX_I_ORIENT: Final[str] = "I_orient"
"""Index I on the TCP orientation: the same criterion, ``A`` built from the tool's angular Jacobian."""

TASK_INDEX_NAMES: Final[tuple[str, ...]] = (INDEX_I, INDEX_I_ORIENT)
"""The task-oriented indices: ``phi = tr(A (M + Pi)^-1)`` minimised; they differ only in the weight ``A`` the caller passes."""

DESIGN_INDEX_NAMES: Final[tuple[str, ...]] = (*INDEX_NAMES, *TASK_INDEX_NAMES)
"""Every index :func:`select_configurations` maximises: O1-O5, I and I_orient."""

START_GREEDY: Final[str] = "greedy"
"""Start design: lazy greedy forward selection on the ridge-regularised log det."""

START_RANDOM: Final[str] = "random"
"""Start design: ``n`` distinct candidates drawn uniformly with ``rng``."""

STOP_MAX_EXCURSION: Final[str] = "no improvement by excursions up to the maximum length"
"""Stop reason: both directions failed at ``max_excursion`` (DETMAX converged)."""

STOP_MAX_ITERATIONS: Final[str] = "maximum number of iterations reached"
"""Stop reason: ``max_iterations`` excursions were tried."""

Item = TypeVar("Item")
Result = TypeVar("Result")

ProgressCallback = Callable[[int, float], None]
"""``progress(iteration, value)``: called with iteration 0 (the start design) and
after every excursion with the index value of the current design."""


@dataclass(frozen=True)
class DetmaxSettings:
    """Settings of :func:`select_configurations`.

    Attributes
    ----------
    start : str
        :data:`START_GREEDY` (default: best start, cheap) or :data:`START_RANDOM`.
    ridge : float
        Greedy start: the regularising matrix is ``ridge`` times the mean
        per-candidate information diagonal ``diag(M_pool) / N`` (dimensionless,
        > 0); being diagonal in the parameters, it keeps O1's choice invariant
        to column scaling.
    max_excursion : int
        Longest excursion tried (number of points added then removed), >= 1.
        ``max_excursion = 1`` is the classical greedy-plus-exchange method.
    max_iterations : int
        Largest number of excursions (each direction of each length counts
        as one), >= 0.
    min_improvement : float
        Relative increase of the index required to accept an excursion
        (dimensionless, >= 0).
    refresh_every : int
        Number of rank-``r`` updates after which ``M`` is recomputed from the
        design (>= 1).
    chunk_size : int
        Candidates processed together in the vectorised pool operations; bounds
        the temporary memory to about ``chunk_size * r * m * 8`` bytes (>= 1).
    screen_batch : int
        Candidates confirmed exactly in the first batch of a screened (bounded)
        argmax (>= 1).
    screen_growth : int
        O2-O5: factor by which each further batch of a screened argmax grows (>= 2).
    screen_subspace : int
        O2-O5: number ``s`` of the smallest eigenvectors of ``M`` onto which the
        blocks are projected for bound (B3) (>= 1; at most ``m`` is used).
    flush_fraction : float
        O1 (and the greedy start): when more than ``flush_fraction * N``
        candidates' bounds beat the best exact gain of an addition, one pass over
        the pool re-bounds them all instead of tightening each (a pass reads the
        pool in order, a tightening gathers its rows); in (0, 1].  It changes no
        choice, only speed.
    singular_rtol : float
        An information matrix whose eigenvalue ratio ``lambda_min / lambda_max``
        is at most this value is singular: a start design that is, is rejected,
        and an O1 removal that would make it so ends the excursion (in (0, 1)).
    threads : int or None
        O1 (and the greedy start): threads sharing each pass over the pool, a
        chunk of candidates each.  None (default): the cores this process may
        use, at most :data:`MAX_PASS_THREADS`, for a pool of more than
        :data:`THREADED_PASS_FROM` candidates, one thread for a smaller one
        (where starting threads costs more than it saves) and in a worker
        process of a process pool or Dask (its siblings share the cores).  Every chunk is
        computed the same way whatever the thread count, so it changes no
        choice and no value, only speed (>= 1).
    """

    start: str = START_GREEDY
    ridge: float = 1e-6
    max_excursion: int = 4
    max_iterations: int = 10_000
    min_improvement: float = 1e-9
    refresh_every: int = 64
    chunk_size: int = 16_384
    screen_batch: int = 16
    screen_growth: int = 2
    screen_subspace: int = 8
    flush_fraction: float = 0.25
    singular_rtol: float = 1e-12
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.start not in (START_GREEDY, START_RANDOM):
            raise ValueError(f"start must be {START_GREEDY!r} or {START_RANDOM!r}; got {self.start!r}")
        if not self.ridge > 0.0:
            raise ValueError(f"ridge must be > 0; got {self.ridge}")
        for name, low in (
            ("max_excursion", 1),
            ("max_iterations", 0),
            ("refresh_every", 1),
            ("chunk_size", 1),
            ("screen_batch", 1),
            ("screen_growth", 2),
            ("screen_subspace", 1),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
        if not self.min_improvement >= 0.0:
            raise ValueError(f"min_improvement must be >= 0; got {self.min_improvement}")
        if not 0.0 < self.flush_fraction <= 1.0:
            raise ValueError(f"flush_fraction must be in (0, 1]; got {self.flush_fraction}")
        if not 0.0 < self.singular_rtol < 1.0:
            raise ValueError(f"singular_rtol must be in (0, 1); got {self.singular_rtol}")
        if self.threads is not None and (isinstance(self.threads, bool) or not isinstance(self.threads, (int, np.integer)) or self.threads < 1):
            raise ValueError(f"threads must be None or an integer >= 1; got {self.threads!r}")


@dataclass(frozen=True)
class SelectionResult:
    """Outcome of :func:`select_configurations`.

    Attributes
    ----------
    indices : numpy.ndarray of int, shape (n,)
        Chosen candidates (rows of ``blocks``), distinct, in increasing order.
    index : str
        The index that was maximised (one of :data:`INDEX_NAMES`).
    history : numpy.ndarray, shape (iterations + 1,)
        Value of that index for the current design: ``history[0]`` for the
        start design, ``history[t]`` after excursion ``t`` (paper Figure 4).
        Non-decreasing.
    observability : ObservabilityIndices
        O1-O5 of the chosen design, from the SVD of its stacked blocks.
    iterations : int
        Number of excursions tried.
    excursion_lengths : numpy.ndarray of int, shape (iterations,)
        Signed length of each excursion: ``+k`` added ``k`` points then removed
        ``k``; ``-k`` removed first.
    accepted : numpy.ndarray of bool, shape (iterations,)
        Whether each excursion improved the design and was kept.
    stop_reason : str
        :data:`STOP_MAX_EXCURSION` or :data:`STOP_MAX_ITERATIONS`.
    start_indices : numpy.ndarray of int, shape (n,)
        The start design, in increasing order.
    exact_evaluations : int
        Candidate designs whose criterion was computed exactly while choosing
        additions and removals: the greedy start's log-determinant gains (none
        for a given ``start_indices``), plus the determinant-lemma evaluations of
        O1 or the ``m x m`` eigenvalue problems of O2-O5.  Measures the effect of
        the screening.
    """

    indices: NDArray[np.intp]
    index: str
    history: NDArray[np.float64] = field(repr=False)
    observability: ObservabilityIndices
    iterations: int
    excursion_lengths: NDArray[np.intp] = field(repr=False)
    accepted: NDArray[np.bool_] = field(repr=False)
    stop_reason: str
    start_indices: NDArray[np.intp] = field(repr=False)
    exact_evaluations: int

    @property
    def value(self) -> float:
        """Index value of the chosen design (``history[-1]``)."""
        return float(self.history[-1])

    @property
    def start_value(self) -> float:
        """Index value of the start design (``history[0]``)."""
        return float(self.history[0])

    @property
    def status(self) -> str:
        """Why DETMAX stopped: :attr:`stop_reason` (a selection that fails raises instead)."""
        return self.stop_reason

    @property
    def success(self) -> bool:
        """Always True: a design is returned only when it is regular."""
        return True

    @property
    def message(self) -> str:
        """One line: the index value, the iterations, the start value."""
        return f"{self.index} = {self.value:.6g} after {self.iterations} DETMAX iterations (start {self.start_value:.6g})"

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: ``index``, ``chosen_pool_rows``, ``history``, ``final_indices``, ``iterations``, ``stop_reason``
        (the keys of ``wrenchcal select --json``, in its order)."""
        return {
            "index": self.index,
            "chosen_pool_rows": np.asarray(self.indices).tolist(),
            "history": [float(v) for v in self.history],
            "final_indices": self.observability.as_dict(),
            "iterations": int(self.iterations),
            "stop_reason": self.stop_reason,
        }


# --------------------------------------------------------------------------- pool


class _Pool:
    """The candidate blocks (float64 or float32), with a transposed, chunked float64 copy made on demand.

    ``chunks[c]`` holds candidates ``bounds[c][0]:bounds[c][1]`` as an array of
    shape ``(m, r * size)`` with entry ``[k, i * size + j] = blocks[start + j, i, k]``,
    so that ``X @ chunk`` for an ``(p, m)`` matrix ``X`` reshapes to ``(p, r, size)``.
    Only O2-O5 use it (built on first use); O1 works on ``blocks`` in place.
    """

    def __init__(self, blocks: NDArray[np.floating], chunk_size: int) -> None:
        self.blocks = blocks
        self.size, self.rows, self.params = blocks.shape
        self.bounds = [
            (start, min(start + chunk_size, self.size)) for start in range(0, self.size, chunk_size)
        ]
        self.pass_step = min(chunk_size, PASS_CHUNK)  # candidates per chunk of a pass over the pool
        self.pass_bounds = [(start, min(start + self.pass_step, self.size)) for start in range(0, self.size, self.pass_step)]
        self._chunks: list[NDArray[np.float64]] | None = None
        self._blocks32: NDArray[np.float32] | None = None
        self._row_norms: NDArray[np.float32] | None = None

    @property
    def blocks32(self) -> NDArray[np.float32]:
        """The blocks in float32 (the caller's array if it is float32), for the screening bounds."""
        if self._blocks32 is None:
            self._blocks32 = self.blocks if self.blocks.dtype == np.float32 else self.blocks.astype(np.float32)
        return self._blocks32

    @property
    def row_norms(self) -> NDArray[np.float32]:
        """``||J_ia||`` of every row of every block, shape ``(N, r)``, rounded up by the float32 error."""
        if self._row_norms is None:
            norms = np.empty((self.size, self.rows), dtype=np.float32)
            for a, b in self.bounds:
                rows = self.rows_of(a, b)
                norms[a:b] = np.sqrt(np.einsum("ij,ij->i", rows, rows)).reshape(b - a, self.rows) * (1.0 + 1e-6)
            self._row_norms = norms
        return self._row_norms

    @property
    def chunks(self) -> list[NDArray[np.float64]]:
        if self._chunks is None:
            self._chunks = [
                np.ascontiguousarray(self.blocks[a:b].transpose(2, 1, 0), dtype=np.float64).reshape(self.params, -1)
                for a, b in self.bounds
            ]
        return self._chunks

    def rows_of(self, a: int, b: int) -> NDArray[np.float64]:
        """The rows of candidates ``a:b`` as one float64 matrix, shape ``((b - a) * r, m)``."""
        return np.asarray(self.blocks[a:b], dtype=np.float64).reshape(-1, self.params)

    def gather(self, indices: NDArray[np.intp]) -> NDArray[np.float64]:
        """The float64 blocks of ``indices``, shape ``(len(indices), r, m)``."""
        return np.asarray(self.blocks[indices], dtype=np.float64)

    def project(self, basis_t: NDArray[np.float64], chunk: int) -> NDArray[np.float64]:
        """``basis_t @ J_j^T`` for the candidates of one chunk, shape ``(p, r, size)``."""
        a, b = self.bounds[chunk]
        return (basis_t @ self.chunks[chunk]).reshape(basis_t.shape[0], self.rows, b - a)

    def information(self, indices: NDArray[np.intp]) -> NDArray[np.float64]:
        """``sum_i J_i^T J_i`` over ``indices``, shape ``(m, m)``."""
        stacked = self.gather(indices).reshape(-1, self.params)
        return stacked.T @ stacked

    def column_squares(self) -> NDArray[np.float64]:
        """``sum_i ||J_i[:, k]||^2`` over the pool, shape ``(m,)`` (float64, chunked)."""
        if self.blocks.dtype == np.float64:
            return np.einsum("nij,nij->j", self.blocks, self.blocks)
        total = np.zeros(self.params)
        for a, b in self.bounds:
            rows = self.rows_of(a, b)
            total += np.einsum("ij,ij->j", rows, rows)
        return total


THREADED_PASS_FROM: Final[int] = 200_000
"""Pools of more than this many candidates share O1's passes among threads by default
(:attr:`DetmaxSettings.threads`): a pass then takes about a second, and the threads' start
and the Python work between numpy calls are small beside it."""

MAX_PASS_THREADS: Final[int] = 4
"""Most threads :attr:`DetmaxSettings.threads` = None uses: a pass is bound by memory
bandwidth beyond a few cores."""


def pass_threads(settings_threads: int | None, size: int, threaded_from: int = THREADED_PASS_FROM) -> int:
    """Threads for O1's passes over a pool of ``size`` candidates (see :attr:`DetmaxSettings.threads`).

    ``threaded_from``: the size above which more than one thread is used (other
    batched work, such as the pool's inverse kinematics, has its own).
    """
    if settings_threads is not None:
        return int(settings_threads)
    if size <= threaded_from:
        return 1
    from multiprocessing import parent_process  # here: only large pools need it, and the import is not free

    if parent_process() is not None:
        return 1  # a worker process (sweep --workers, Dask): its siblings share the cores
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cores, MAX_PASS_THREADS))


def map_in_threads(function: Callable[[Item], Result], items: Sequence[Item], threads: int) -> list[Result]:
    """``[function(item) for item in items]``, shared among ``threads`` threads (in order; a call's exception is re-raised).

    Used for batched numpy work (numpy releases the GIL in its loops) whose
    items are independent, so that the results do not depend on the thread count.
    """
    if threads == 1 or len(items) <= 1:
        return [function(item) for item in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(threads) as executor:
        return list(executor.map(function, items))


PASS_CHUNK: Final[int] = 8192
"""Candidates per chunk of O1's float32 passes over the pool (at most ``chunk_size``):
the chunk's products, about ``8192 r m`` floats (3.5 MB for the UR5e), stay in the
processor's last-level cache, and two threads share a pass with little overhead
(a Hadamard pass over 10⁶ UR5e blocks on two cores: 0.10 s, 0.12-0.14 s with 4096)."""

FLOAT32_UNIT: Final[float] = 2.0**-24
"""Unit roundoff of float32, for the error bounds of the float32 screening."""

SHRINK_MARGIN: Final[float] = 1e-6
"""Relative margin on the shrink factor ``lambda_min(start^-1 end)`` of an accepted excursion
(:meth:`_GainBounds.commit`): the eigenvalue's rounding error is about ``m u kappa(start)``,
below 10⁻⁸ for a condition number up to 10⁶, and a start worse than that loses only this bound's
tightness, never its validity, while the factor stays above zero."""

LOG_BOUND_SAFETY: Final[float] = 1e-9
"""Added to every stored log bound of the O1 screening: a margin for rounding
(the bounds are products of exact values and shrink factors)."""


def _float32_gemm_error(matrix: NDArray[np.float64], params: int) -> float:
    """``gamma_{m+2} ||matrix||_F``: with a row's norm, the error bound of that row of ``J_i matrix^T`` in float32.

    Higham's bound for a dot product of length ``m`` in float32, with the two
    inputs rounded to float32: ``|fl(x.y) - x.y| <= gamma_{m+2} |x|.|y|``, and
    ``|x|.|y| <= ||x|| ||y||`` by Cauchy-Schwarz.
    """
    terms = (params + 2) * FLOAT32_UNIT
    return terms / (1.0 - terms) * float(np.linalg.norm(matrix)) * (1.0 + 1e-6)


HADAMARD_RELATIVE_MARGIN: Final[float] = 2.0**-16
"""Relative margin of the float32 Hadamard bounds (:func:`_float32_hadamard_bounds`): 256 float32
unit roundoffs, wide beside the float32 roundings of each row's value ``y`` (about ``13 u``
relative in all); a relative error ``d`` of every ``y`` moves ``sum_a log(1 + y_a)`` by at most
``d`` relative (``log(1 + y (1 + d)) - log(1 + y) <= d y / (1 + y) <= d log(1 + y)``)."""

HADAMARD_ABSOLUTE_MARGIN: Final[float] = 64 * FLOAT32_UNIT
"""Absolute margin of the log form of the float32 Hadamard bounds: the float64 product of the
``r`` factors ``1 + y_a`` and its logarithm are off by a few ``2^-53`` relative of the product,
a few ``10^-16`` in the log, where the sum of logs of tiny ``y`` may itself be that small."""


def _float32_hadamard_bounds(
    rows32: NDArray[np.float32],
    norms: NDArray[np.float32],
    matrix: NDArray[np.float64],
    rows: int,
    out: NDArray[np.float32] | None = None,
) -> NDArray[np.float64]:
    """Upper bounds of Hadamard's bound ``sum_a log(1 + ||matrix J_ia^T||^2)`` of every block, from one float32 product.

    Parameters
    ----------
    rows32 : ndarray of float32, shape (c r, m)
        The candidates' rows.
    norms : ndarray of float32, shape (c, r)
        Their row norms (rounded up).
    matrix : ndarray, shape (p, m)
        The whitener ``W`` (``M^-1 = W^T W``).
    rows : int
        ``r``, rows per block.
    out : ndarray of float32, optional
        C-contiguous, at least ``c r p`` entries: receives the product (no new array for it).

    Returns
    -------
    ndarray, shape (c,)

    With ``x = matrix J_ia^T`` and its float32 value ``x'``, ``||x - x'|| <= e =
    gamma ||matrix||_F ||J_ia||`` (:func:`_float32_gemm_error`), so ``y_a =
    ||x||^2 <= (||x'|| (1 + t) + e)^2``, ``t`` the float32 sum of squares' own
    relative error.  That value is computed in float32 (a few roundings, all of
    positive terms: ``y_a <= y'_a (1 + 13 u)``), and the sum of logs is bounded
    without a logarithm per row, by the smaller of ``sum_a y_a`` (``log(1 + y) <=
    y``: tight for small ``y``) and ``log prod_a (1 + y_a)`` in float64 (one
    logarithm per block), with the margins :data:`HADAMARD_RELATIVE_MARGIN` and
    :data:`HADAMARD_ABSOLUTE_MARGIN`; ``1e-30`` more keeps the bound of a block whose
    float32 values underflow above zero.
    """
    count = rows32.shape[0]
    target = None if out is None else out.reshape(-1)[: count * matrix.shape[0]].reshape(matrix.shape[0], count)
    proj_t = np.matmul(matrix.astype(np.float32), rows32.T, out=target)  # x'^T of every row, (p, c r)
    terms = max(matrix.shape[0], 1) * FLOAT32_UNIT
    root = np.sqrt(np.add.reduce(np.square(proj_t, out=proj_t), axis=0)).reshape(-1, rows)  # a row at a time: error gamma_p
    root *= np.float32(1.0 + terms / (1.0 - terms))
    root += norms * np.float32(_float32_gemm_error(matrix, matrix.shape[1]))
    squares = np.square(root, out=root).T.astype(np.float64)  # (r, c)
    total, product = squares[0].copy(), squares[0] + 1.0
    for a in range(1, rows):
        total += squares[a]
        product *= squares[a] + 1.0
    with np.errstate(over="ignore"):
        by_logs = np.log(product) * (1.0 + HADAMARD_RELATIVE_MARGIN) + HADAMARD_ABSOLUTE_MARGIN
    return np.minimum(total * (1.0 + HADAMARD_RELATIVE_MARGIN), by_logs) + 1e-30


class _GainBounds:
    r"""Upper bounds of every candidate's O1 gain ``g_i(M) = log det(I + J_i M^-1 J_i^T)``.

    Each candidate ``i`` holds ``key_i = log b_i + L_i``: a bound ``b_i >=
    g_i(M_i)`` valid at the information matrix ``M_i`` of the time it was set
    (an exact gain, or Hadamard's bound ``sum_a log(1 + (Q_i)_aa)`` from a pass
    over the pool), and the value ``L_i`` that the *level* ``L`` had then.
    ``L`` starts at 0 and adds ``log(1 - lambda_max(Q_a))`` at every removal
    of ``a`` (``J_a^T J_a ⪯ lambda_max(Q_a) M``), nothing at an addition, so
    that the current ``M ⪰ exp(L - L_i) M_i``.  Then ``Q_i(M) ⪯ Q_i(M_i) s`` with
    ``s = exp(L_i - L) >= 1``, and ``log(1 + s x) <= s log(1 + x)`` gives

    .. math::  g_i(M) \le s\, g_i(M_i) \le \exp(\text{key}_i - L),

    a bound for the current design with no pass over the pool; a candidate is
    a contender when ``key_i > log g* + L`` for the best exact gain ``g*``.
    Keys are restored exactly after a rejected excursion (the keys it changed
    are saved), so only accepted changes of the design loosen them.
    """

    def __init__(self, pool: _Pool, packed: _Packed, settings: DetmaxSettings) -> None:
        self.pool = pool
        self.packed = packed
        self.settings = settings
        self.key = np.full(pool.size, np.inf)
        self.level = 0.0
        self.saved: list[tuple[NDArray[np.intp] | slice, NDArray[np.float64]]] | None = None
        self.evaluations = 0
        self.passes = 0
        self.hadamard_is_tight = True
        self.threads = pass_threads(settings.threads, pool.size)
        self._scratch = threading.local()  # each thread's float32 product buffer, reused by every pass

    def _product32(self) -> NDArray[np.float32]:
        """This thread's buffer for the float32 products of one pass chunk (``pass_step r m`` entries)."""
        buffer: NDArray[np.float32] | None = getattr(self._scratch, "buffer", None)
        if buffer is None:
            buffer = np.empty(self.pool.pass_step * self.pool.rows * self.pool.params, dtype=np.float32)
            self._scratch.buffer = buffer
        return buffer

    def _each_chunk(self, work: Callable[[int, int], None]) -> None:
        """``work(a, b)`` for every pass chunk ``a:b`` of the pool, shared among :attr:`threads` threads.

        Each call writes only its own slice of its outputs, so the result does
        not depend on the number of threads or the order they run in.
        """
        map_in_threads(lambda bounds: work(*bounds), self.pool.pass_bounds, self.threads)

    def _set(self, where: NDArray[np.intp] | slice, keys: NDArray[np.float64]) -> None:
        if self.saved is not None:
            self.saved.append((where, self.key[where].copy()))
        self.key[where] = keys

    def _keys(self, bounds: NDArray[np.float64]) -> NDArray[np.float64]:
        with np.errstate(divide="ignore"):
            return np.log(bounds) + (self.level + LOG_BOUND_SAFETY)

    def _gemm_error(self, whitener: NDArray[np.float64]) -> float:
        """``gamma ||whitener||_F``: with the row norms, the error bound of a float32 row of ``J_i whitener^T``.

        Higham's bound for a dot product of length ``m`` in float32, with the two
        inputs rounded to float32: ``|fl(x.y) - x.y| <= gamma_{m+2} |x|.|y|``, and
        ``|x|.|y| <= ||x|| ||y||`` by Cauchy-Schwarz.
        """
        return _float32_gemm_error(whitener, self.pool.params)

    def _hadamard(self, rows32: NDArray[np.float32], norms: NDArray[np.float32], whitener: NDArray[np.float64]) -> NDArray[np.float64]:
        """Upper bounds of Hadamard's bound ``sum_a log(1 + (Q_i)_aa)``, from float32 (:func:`_float32_hadamard_bounds`).

        ``rows32`` are the candidates' rows ``(c r, m)``, ``norms`` their row norms ``(c, r)``.
        """
        return _float32_hadamard_bounds(rows32, norms, whitener, self.pool.rows, out=self._product32())

    def full_pass(self, whitener: NDArray[np.float64]) -> None:
        """Hadamard's bound of every candidate at ``M^-1 = whitener^T whitener`` (one float32 pass, ``O(N r m^2)``)."""
        hadamard = np.empty(self.pool.size)
        blocks32, norms = self.pool.blocks32, self.pool.row_norms

        def chunk(a: int, b: int) -> None:
            hadamard[a:b] = self._hadamard(blocks32[a:b].reshape(-1, self.pool.params), norms[a:b], whitener)

        self._each_chunk(chunk)
        self._set(slice(None), np.minimum(self.key, self._keys(hadamard)))
        self.passes += 1

    def tighten(self, candidates: NDArray[np.intp], whitener: NDArray[np.float64]) -> None:
        """Hadamard's bound of ``candidates`` (a fraction of the cost of their exact gains), a pass chunk at a time."""
        hadamard = np.empty(candidates.shape[0])
        step = self.pool.pass_step
        for start in range(0, candidates.shape[0], step):
            part = candidates[start : start + step]
            rows32 = self.pool.blocks32[part].reshape(-1, self.pool.params)
            hadamard[start : start + part.shape[0]] = self._hadamard(rows32, self.pool.row_norms[part], whitener)
        self._set(candidates, np.minimum(self.key[candidates], self._keys(hadamard)))

    def logdet_pass(self, whitener: NDArray[np.float64], excluded: NDArray[np.bool_]) -> None:
        """Upper bounds of every candidate's gain from a float32 product (one pass); the keys become them.

        With ``X = J_i whitener^T`` (``r x m``), its float32 value ``X'`` (``||X - X'||_F <= D =
        gamma ||J_i||_F ||whitener||_F``, see :meth:`_gemm_error`) and ``A = I + X' X'^T`` (in
        float64), concavity of ``log det`` gives ``g_i <= log det A + tr(A^-1 (X X^T - X' X'^T))``,
        and since ``A ⪰ I`` and ``||A^-1/2 X'||_F^2 = tr(X'^T A^-1 X') <= r``, the last term is at
        most ``2 sqrt(r) D + D^2``.  Also decides whether the next pass should try Hadamard's
        bound first: whether it would have left at most ``flush_fraction * N`` contenders.
        """
        upper = np.empty(self.pool.size)
        hadamard = np.empty(self.pool.size)
        blocks32, norms = self.pool.blocks32, self.pool.row_norms
        whitener32 = whitener.astype(np.float32)
        rows, params = self.pool.rows, self.pool.params
        gemm_error = self._gemm_error(whitener)

        def chunk(a: int, b: int) -> None:
            count = b - a
            # X'^T of every candidate, [k, i r + a] = (whitener J_i^T)[k, a], then in float64 as [a, k, i]
            white32 = np.matmul(whitener32, blocks32[a:b].reshape(-1, params).T, out=self._product32()[: params * rows * count].reshape(params, rows * count))
            white = np.ascontiguousarray(white32.reshape(params, count, rows).transpose(2, 0, 1), dtype=np.float64)
            forms = self.packed.gram_rows(white)
            error = np.sqrt(np.einsum("ij,ij->i", norms[a:b], norms[a:b], dtype=np.float64)) * gemm_error
            logdet = self.packed.logdet(self.packed.identity_plus(forms, 1.0))
            upper[a:b] = logdet + 2.0 * math.sqrt(rows) * error + error * error
            hadamard[a:b] = np.log1p(forms[self.packed.diagonal]).sum(axis=0)

        self._each_chunk(chunk)
        self._set(slice(None), np.minimum(self.key, self._keys(upper)))
        self.passes += 1
        upper[excluded] = -np.inf
        self.hadamard_is_tight = np.count_nonzero(hadamard[~excluded] > upper.max()) <= self.settings.flush_fraction * self.pool.size

    def exact(self, candidates: NDArray[np.intp], whitener: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exact gains of ``candidates`` (``Q_i`` from scratch, ``chunk_size`` at a time); their keys become those gains."""
        gains = np.empty(candidates.shape[0])
        for start in range(0, candidates.shape[0], self.settings.chunk_size):
            part = candidates[start : start + self.settings.chunk_size]
            forms = _whitened_forms(self.packed, self.pool.blocks, part, whitener)
            gains[start : start + part.shape[0]] = self.packed.logdet(self.packed.identity_plus(forms, 1.0))
        self._set(candidates, self._keys(gains))
        self.evaluations += candidates.shape[0]
        return gains

    def best_addition(self, whitener: NDArray[np.float64], excluded: NDArray[np.bool_]) -> int | None:
        """Exact argmax of the gain over the candidates not ``excluded``, or None if every one is."""
        keys = np.where(excluded, -np.inf, self.key)
        n_open = int(np.count_nonzero(keys > -np.inf))
        if n_open == 0:
            return None
        count = min(self.settings.screen_batch, n_open)
        top = np.argpartition(-keys, count - 1)[:count]
        gains = self.exact(top, whitener)
        best, best_gain = int(top[np.argmax(gains)]), float(gains.max())
        keys[top] = -np.inf
        with np.errstate(divide="ignore"):
            threshold = math.log(best_gain) + self.level if best_gain > 0.0 else -np.inf
        contenders = np.flatnonzero(keys > threshold)
        many = self.settings.flush_fraction * self.pool.size
        if contenders.shape[0] > many and self.hadamard_is_tight:
            self.full_pass(whitener)
            keys = np.where(excluded, -np.inf, self.key)
            keys[top] = -np.inf
            contenders = np.flatnonzero(keys > threshold)
        if contenders.shape[0] > many:  # Hadamard's bound is loose while the Q_i are large
            self.logdet_pass(whitener, excluded)
            keys = np.where(excluded, -np.inf, self.key)
            count = min(self.settings.screen_batch, n_open)
            top = np.argpartition(-keys, count - 1)[:count]
            gains = self.exact(top, whitener)
            best, best_gain = int(top[np.argmax(gains)]), float(gains.max())
            keys[top] = -np.inf
            with np.errstate(divide="ignore"):
                threshold = math.log(best_gain) + self.level if best_gain > 0.0 else -np.inf
            contenders = np.flatnonzero(keys > threshold)
        if contenders.shape[0] > self.settings.screen_batch and self.hadamard_is_tight:
            self.tighten(contenders, whitener)
            contenders = contenders[self.key[contenders] > threshold]
        # the rest in decreasing order of their bounds, in growing batches, until no bound beats the best gain
        contenders = contenders[np.argsort(-self.key[contenders], kind="stable")]
        start, batch = 0, self.settings.screen_batch
        while start < contenders.shape[0] and self.key[contenders[start]] > threshold:
            part = contenders[start : start + batch]
            part = part[self.key[part] > threshold]
            values = self.exact(part, whitener)
            pos = int(np.argmax(values))
            if values[pos] > best_gain:
                best, best_gain = int(part[pos]), float(values[pos])
                threshold = math.log(best_gain) + self.level if best_gain > 0.0 else -np.inf
            start, batch = start + batch, batch * self.settings.screen_growth
        return best

    def removed(self, largest_eigenvalue: float) -> None:
        """Record the removal of a point with ``lambda_max(Q_a) = largest_eigenvalue`` (< 1)."""
        self.level += math.log(max(1.0 - largest_eigenvalue, 1e-300))

    def snapshot(self) -> float:
        self.saved = []
        return self.level

    def restore(self, level: float) -> None:
        if self.saved is not None:
            for where, keys in reversed(self.saved):
                self.key[where] = keys
        self.saved, self.level = None, level

    def commit(self, level: float, start: NDArray[np.float64], end: NDArray[np.float64]) -> None:
        """An accepted excursion took ``M`` from ``start`` (level ``level``) to ``end``: raise the level if that is tighter.

        The level :meth:`removed` kept during the excursion multiplies the shrink
        factors of its removals and ignores its additions.  The excursion as a
        whole gives ``end ⪰ c start`` with ``c = lambda_min(start^-1 end)``, the
        smallest generalised eigenvalue, which after an exchange of similar
        points is close to 1; ``c`` is capped at 1 (where ``end`` is larger than
        ``start`` in every direction, the gains only fell, and the stored bounds
        stay as they are: ``log(1 + s x) <= s log(1 + x)`` needs ``s >= 1``).  So every key set before the excursion is valid
        with the level ``level + log c``; a key set during it keeps its bound
        exactly (it is raised by as much as the level).  ``c`` is used with a
        relative margin :data:`SHRINK_MARGIN`, wide beside the rounding of the
        ``m x m`` eigenvalue problem for any regular ``start``.
        """
        touched = np.zeros(self.pool.size, dtype=bool)
        for where, _ in self.saved or ():
            touched[where] = True
        self.saved = None
        whitener = np.linalg.inv(np.linalg.cholesky(start))
        # at most 1: the bound s b_i needs s >= 1 (log(1 + s x) <= s log(1 + x) fails below), and an M
        # grown in every direction (c > 1) leaves every gain at most its old bound, no lower
        shrink = min(1.0, float(np.linalg.eigvalsh(whitener @ end @ whitener.T)[0]) * (1.0 - SHRINK_MARGIN))
        if not shrink > 0.0:
            return
        raised = level + math.log(shrink)
        if raised > self.level:
            self.key[touched] += raised - self.level
            self.level = raised


class _Packed:
    """Symmetric ``r x r`` matrices of many candidates, stored as upper triangles ``(p, N)``."""

    def __init__(self, r: int) -> None:
        self.r = r
        self.rows, self.cols = np.triu_indices(r)
        self.position = np.empty((r, r), dtype=np.intp)
        self.position[self.rows, self.cols] = np.arange(self.rows.shape[0])
        self.position[self.cols, self.rows] = np.arange(self.rows.shape[0])
        self.diagonal = self.position[np.arange(r), np.arange(r)]

    def gram(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Packed ``X_j^T X_j`` of ``x`` of shape ``(K, r, c)``: entry ``(a, b)`` is ``sum_k x[k,a] x[k,b]``."""
        out = np.empty((self.rows.shape[0], x.shape[2]))
        for p, (a, b) in enumerate(zip(self.rows, self.cols)):
            np.einsum("kc,kc->c", x[:, a], x[:, b], out=out[p])
        return out

    def gram_rows(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Packed ``X_j X_j^T`` of ``x`` of shape ``(r, K, c)`` (``x[a, :, j]`` row ``a`` of ``X_j``): ``(p, c)``."""
        out = np.empty((self.rows.shape[0], x.shape[2]))
        for p, (a, b) in enumerate(zip(self.rows, self.cols)):
            np.einsum("kc,kc->c", x[a], x[b], out=out[p])
        return out

    def identity_plus(self, packed: NDArray[np.float64], sign: float) -> NDArray[np.float64]:
        """Packed ``I + sign * Q`` for packed ``Q`` of shape ``(p, c)``."""
        out = sign * packed
        out[self.diagonal] += 1.0
        return out

    def logdet(self, packed: NDArray[np.float64]) -> NDArray[np.float64]:
        """Log-determinants of packed matrices ``(p, c)``; ``-inf`` where not positive definite (:func:`_cholesky_stack`)."""
        _, pivots, positive = _cholesky_stack(lambda i, j: packed[self.position[i, j]], self.r, packed.shape[1])
        out = np.log(pivots).sum(axis=0)
        out[~positive] = -np.inf
        return out


def _cholesky_stack(
    entry: Callable[[int, int], NDArray[np.float64]], rows: int, count: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Cholesky factors of ``count`` symmetric ``rows x rows`` matrices, vectorised over the matrices.

    ``entry(i, j)`` (``i >= j``) is entry ``(i, j)`` of every matrix, shape
    ``(count,)``.  Returns the factors ``L`` ``(rows, rows, count)``, the pivots
    ``L_jj^2`` ``(rows, count)`` and whether each matrix is positive definite
    ``(count,)``; from a matrix's first pivot that is not positive on, its pivots
    are taken as 1 (its factor then means nothing).
    """
    lower = np.zeros((rows, rows, count))
    pivots = np.empty((rows, count))
    positive = np.ones(count, dtype=bool)
    for j in range(rows):
        pivot = entry(j, j) - np.einsum("kc,kc->c", lower[j, :j], lower[j, :j])
        positive &= pivot > 0.0
        pivots[j] = np.where(positive, pivot, 1.0)
        root = np.sqrt(pivots[j])
        lower[j, j] = root
        for i in range(j + 1, rows):
            dot = np.einsum("kc,kc->c", lower[i, :j], lower[j, :j])
            lower[i, j] = (entry(i, j) - dot) / root
    return lower, pivots, positive


def _argmax_by_bounds(
    upper: NDArray[np.float64],
    evaluate: Callable[[NDArray[np.intp]], NDArray[np.float64]],
    first_batch: int,
    growth: int,
    refine: Callable[[NDArray[np.intp]], NDArray[np.float64]] | None = None,
    tighten: Callable[[], NDArray[np.float64]] | None = None,
    tighten_above: int = 0,
) -> tuple[int | None, int]:
    """Exact argmax of ``evaluate`` over the candidates with a finite upper bound.

    ``upper[i] >= evaluate([i])`` must hold; ``upper[i] = -inf`` excludes ``i``.
    Candidates are taken in decreasing order of their bound, in batches of
    ``first_batch``, each next batch ``growth`` times larger.  In a batch, the
    bounds are first tightened by ``refine`` (if given; it must return valid,
    tighter upper bounds), then the candidates whose bound still beats the best
    exact value are evaluated.  The search stops when no candidate left
    unevaluated has a bound above the best exact value, so the result is the
    brute-force argmax.  ``upper`` is overwritten with the tightened bounds and
    the exact values (all still valid upper bounds).  ``tighten`` (if given)
    returns fresh upper bounds of every candidate; it is called once, after the
    first batch, if more than ``tighten_above`` candidates are still above the
    best exact value (when a pass over the pool is cheaper than checking them).

    Returns
    -------
    best : int or None
        Index of the best candidate, None when every candidate is excluded.
    evaluations : int
        Number of candidates evaluated exactly.
    """
    exact = np.zeros(upper.shape[0], dtype=bool)
    refined = np.zeros(upper.shape[0], dtype=bool)
    best, best_value, evaluations = None, -np.inf, 0
    batch = first_batch
    while True:
        open_bounds = np.where(exact, -np.inf, upper)
        n_open = int(np.count_nonzero(open_bounds > -np.inf))
        if n_open == 0:
            return best, evaluations
        count = min(batch, n_open)
        top = np.argpartition(-open_bounds, count - 1)[:count]
        if best_value >= open_bounds[top].max():
            return best, evaluations
        if tighten is not None and best is not None and np.count_nonzero(open_bounds > best_value) > tighten_above:
            np.minimum(upper, tighten(), out=upper)
            tighten = None
            continue
        if refine is not None:
            raw = top[~refined[top]]
            upper[raw] = np.minimum(upper[raw], refine(raw))
            refined[raw] = True
        contenders = top[upper[top] > best_value]
        if contenders.shape[0]:
            values = evaluate(contenders)
            upper[contenders] = values
            exact[contenders] = True
            evaluations += contenders.shape[0]
            pos = int(np.argmax(values))
            if values[pos] > best_value:
                best, best_value = int(contenders[pos]), float(values[pos])
        batch = growth * batch


GRAM_ROWS_FROM: Final[int] = 64
"""From this many candidates on, their packed ``Q_i`` are sums over rows of the
transposed products (:meth:`_Packed.gram_rows`), faster than a batched matrix product."""


def _whitened_forms(
    packed: _Packed, blocks: NDArray[np.floating], candidates: NDArray[np.intp], whitener: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Packed ``Q_i = J_i M^-1 J_i^T`` of ``candidates`` for ``M^-1 = whitener^T whitener``, ``(p, b)``."""
    count, (rows, params) = candidates.shape[0], blocks.shape[1:]
    gathered = np.asarray(blocks[candidates], dtype=np.float64).reshape(-1, params)
    if count < GRAM_ROWS_FROM:
        white = (gathered @ whitener.T).reshape(count, rows, params)
        forms = white @ white.transpose(0, 2, 1)
        return forms[:, packed.rows, packed.cols].T
    white_t = (whitener @ gathered.T).reshape(params, count, rows)
    return packed.gram_rows(np.ascontiguousarray(white_t.transpose(2, 0, 1)))


GREEDY_SAMPLE_FROM: Final[int] = 500_000
"""Pools of more than this many candidates run the greedy start's first steps on a sample (:func:`_greedy_start`)."""

GREEDY_SAMPLE: Final[int] = 100_000
"""About this many candidates, every ``ceil(N / GREEDY_SAMPLE)``-th of the pool, make that sample."""


def _greedy_start(pool: _Pool, n: int, settings: DetmaxSettings) -> tuple[NDArray[np.intp], int, _GainBounds]:
    """Lazy greedy forward selection maximising ``log det(R + M)``, ``R = ridge * diag(M_pool) / N``.

    Each step takes the exact argmax of the gain ``log det(I + J_i (R + M)^-1 J_i^T)``
    by :class:`_GainBounds` (``M`` only grows: the gains of earlier steps bound
    the current ones; Hadamard's bound from a pass over the pool where too many
    are stale).

    On a pool of more than :data:`GREEDY_SAMPLE_FROM` candidates, the first
    steps take the exact argmax over a sample, every ``ceil(N / GREEDY_SAMPLE)``-th
    candidate, for as long as the ridge dominates ``R + M`` in some direction:
    while it does, Hadamard's bound is loose and each step needs a log-det pass
    (the costliest pass, about 0.6 s per 10⁶ MedRUE candidates on two cores,
    twelve of them).  Each step of the sample's phase makes a log-det pass over
    the sample, and the first step whose pass finds Hadamard's bound tight
    (:meth:`_GainBounds.logdet_pass`, with the default ``flush_fraction``, so
    that the phase depends on the blocks and the ridge only) is its last; the
    later steps are exact over the whole pool.  The start is then no longer plain
    greedy's; the DETMAX excursions that follow run over the whole pool
    (``docs/design_selection.md`` has the measured effect on the final index).  On
    blocks with sensor-bias columns (``plan``'s), the first pass already finds the
    bound tight, and the phase is one step.

    Parameters
    ----------
    pool : _Pool
        Candidate blocks (validated by the caller; float64 or float32).
    n : int
        Number of candidates to choose, ``1 <= n <= N``.
    settings : DetmaxSettings
        Uses ``ridge`` (the start is ``ridge * diag(M_pool) / N``),
        ``screen_batch``, ``chunk_size`` and ``flush_fraction``.

    Returns
    -------
    indices : numpy.ndarray of int, shape (n,)
        Chosen candidates, in the order of choice.
    evaluations : int
        Exact gain evaluations performed.
    bounds : _GainBounds
        The gain bounds, valid for ``M`` of the chosen design without the ridge.
    """
    size = pool.size
    ridge = settings.ridge * pool.column_squares() / size
    if np.any(ridge <= 0.0):
        zero = np.flatnonzero(ridge <= 0.0).tolist()
        raise ValueError(f"blocks have all-zero parameter columns {zero} over the pool: the pool has rank < m")
    info = np.diag(ridge)
    order: list[int] = []
    sample_evaluations = 0
    if size > GREEDY_SAMPLE_FROM:
        stride = -(-size // GREEDY_SAMPLE)
        # the sample's passes decide with the default flush_fraction: the phase, like the choices, depends on the blocks and the ridge only
        sample_settings = replace(settings, flush_fraction=DetmaxSettings.flush_fraction)
        sample = _GainBounds(_Pool(np.ascontiguousarray(pool.blocks[::stride]), settings.chunk_size), _Packed(pool.rows), sample_settings)
        in_sample = np.zeros(sample.pool.size, dtype=bool)
        while len(order) < n:
            whitener = np.linalg.inv(np.linalg.cholesky(info))
            sample.logdet_pass(whitener, in_sample)  # at every step, so that each step's tightness is known
            best = sample.best_addition(whitener, in_sample)
            if best is None:
                break
            in_sample[best] = True
            order.append(best * stride)
            block = pool.gather(np.array([best * stride]))[0]
            info += block.T @ block
            if sample.hadamard_is_tight:  # this step's Hadamard bound was tight: the ridge no longer dominates
                break
        sample_evaluations = sample.evaluations
    bounds = _GainBounds(pool, _Packed(pool.rows), settings)
    # at the bare ridge every Q_i is large: the first step is a log-det pass; after the sample's steps, a Hadamard pass
    bounds.hadamard_is_tight = bool(order)
    chosen = np.zeros(size, dtype=bool)
    chosen[order] = True
    for _ in range(len(order), n):
        whitener = np.linalg.inv(np.linalg.cholesky(info))
        best = bounds.best_addition(whitener, chosen)
        if best is None:  # n <= N leaves a candidate at every step
            raise RuntimeError("greedy start: every candidate is excluded")
        order.append(best)
        chosen[best] = True
        block = pool.gather(np.array([best]))[0]
        info += block.T @ block
    # M = (R + M) - R with R ⪯ rho (R + M): the bounds hold for M after the "removal" of the ridge
    scaled_ridge = np.linalg.solve(np.linalg.cholesky(info), np.diag(np.sqrt(ridge)))
    bounds.removed(float(np.linalg.eigvalsh(scaled_ridge @ scaled_ridge.T)[-1]))
    return np.array(order, dtype=np.intp), sample_evaluations + bounds.evaluations, bounds


# ------------------------------------------------------------------ criteria


def _spectral_value(index: str, eigenvalues: NDArray[np.float64]) -> NDArray[np.float64]:
    """O2-O5 from ascending eigenvalues of ``M`` along the last axis (negatives clipped)."""
    lam = np.maximum(eigenvalues, 0.0)
    low, high = lam[..., 0], lam[..., -1]
    safe_high = np.where(high > 0.0, high, 1.0)
    if index == "O2":
        return np.sqrt(low / safe_high)
    if index == "O3":
        return np.sqrt(low)
    if index == "O4":
        return low / np.sqrt(safe_high)
    with np.errstate(divide="ignore"):
        return 1.0 / np.sum(1.0 / np.sqrt(lam), axis=-1)


class _Saved:
    """State of an engine before an excursion: ``M``, the update count, the O1 bounds' level, the I state."""

    def __init__(self, info: NDArray[np.float64], updates: int, level: float = 0.0) -> None:
        self.info = info
        self.updates = updates
        self.level = level
        self.task_state: tuple[NDArray[np.float64], ...] = (info,)


class _DOptimal:
    """O1 state: ``M``, and the gain bounds of every candidate (:class:`_GainBounds`).

    An addition is the exact argmax of ``log det(I + Q_i)`` over the pool;
    removals need ``Q_i`` of the design points only, computed from scratch with
    the Cholesky factor of ``M`` (re-factorised at every step, ``m^3 / 3``
    flops), as are the gains of the contenders of an addition.
    """

    def __init__(self, pool: _Pool, settings: DetmaxSettings, bounds: _GainBounds | None = None) -> None:
        self.pool = pool
        self.packed = _Packed(pool.rows)
        self.settings = settings
        self.removal_evaluations = 0
        self.bounds = bounds
        self.start_evaluations = 0 if bounds is None else bounds.evaluations

    @property
    def evaluations(self) -> int:
        added = 0 if self.bounds is None else self.bounds.evaluations - self.start_evaluations
        return added + self.removal_evaluations

    def load(self, design: NDArray[np.intp]) -> None:
        """Recompute ``M`` from ``design`` (the first call without bounds: Hadamard's bounds by a pass)."""
        self.info = self.pool.information(design)
        if self.bounds is None:
            self.bounds = _GainBounds(self.pool, self.packed, self.settings)
            self.bounds.full_pass(self._whitener())
        self.updates = 0

    @property
    def stale(self) -> bool:
        return self.updates >= self.settings.refresh_every

    def snapshot(self) -> _Saved:
        return _Saved(self.info.copy(), self.updates, cast(_GainBounds, self.bounds).snapshot())

    def restore(self, saved: _Saved) -> None:
        self.info, self.updates = saved.info, saved.updates
        cast(_GainBounds, self.bounds).restore(saved.level)

    def commit(self, saved: _Saved) -> None:
        """The excursion from ``saved`` was accepted: tighten the bounds' level by its net change of ``M``."""
        cast(_GainBounds, self.bounds).commit(saved.level, saved.info, self.info)

    def _whitener(self) -> NDArray[np.float64]:
        return cast(NDArray[np.float64], np.linalg.inv(np.linalg.cholesky(self.info)))

    def best_addition(self, excluded: NDArray[np.bool_]) -> int | None:
        """Candidate maximising ``log det(I + Q_i)``."""
        return cast(_GainBounds, self.bounds).best_addition(self._whitener(), excluded)

    def best_removal(self, design: NDArray[np.intp]) -> int | None:
        forms = _whitened_forms(self.packed, self.pool.blocks, design, self._whitener())
        gains = self.packed.logdet(self.packed.identity_plus(forms, -1.0))
        self.removal_evaluations += design.shape[0]
        pos = int(np.argmax(gains))
        if gains[pos] <= math.log(self.settings.singular_rtol):
            return None
        return int(design[pos])

    def update(self, candidate: int, sign: float) -> None:
        """Add (``sign = +1``) or remove (``sign = -1``) ``candidate``."""
        block = self.pool.gather(np.array([candidate]))[0]
        if sign < 0:
            chol = np.linalg.cholesky(self.info)
            white = np.linalg.solve(chol, block.T)  # L^-1 J_a^T: Q_a = white^T white
            cast(_GainBounds, self.bounds).removed(float(np.linalg.eigvalsh(white.T @ white)[-1]))
        self.info += sign * (block.T @ block)
        self.updates += 1


def _spectral_bounds(
    index: str,
    lam: NDArray[np.float64],
    diag: NDArray[np.float64],
    rows: int,
    sign: float,
    ritz: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Upper bounds of O2-O5 of ``M + sign * J_i^T J_i`` (bounds B1-B3 of the module notes).

    Parameters
    ----------
    index : str
        ``"O2"`` ... ``"O5"``.
    lam : numpy.ndarray, shape (m,)
        Eigenvalues of ``M``, ascending, non-negative.
    diag : numpy.ndarray, shape (s + 1, c) or (m, c)
        ``||J_i v_k||^2`` for the ``s`` smallest eigenvectors and then the largest
        one, or for all ``m`` eigenvectors (required for O5 and with ``ritz``).
    rows : int
        ``r``, the rank bound of ``J_i^T J_i``.
    sign : float
        ``+1`` (addition) or ``-1`` (removal).
    ritz : numpy.ndarray, shape (c, s), optional
        Ascending eigenvalues of the compression of ``M + sign * J_i^T J_i`` onto
        the ``s`` smallest eigenvectors (bound B3).

    Returns
    -------
    numpy.ndarray, shape (c,)
    """
    params = lam.shape[0]
    sub = diag.shape[0] if diag.shape[0] == params else diag.shape[0] - 1
    low = lam[:sub, None] + sign * diag[:sub]  # d_ik (B2)
    top = lam[-1] + sign * diag[-1]  # Rayleigh quotient on v_m
    if index == "O5":
        terms = low if ritz is None else np.vstack([ritz.T, low[ritz.shape[1] :]])
        with np.errstate(divide="ignore", invalid="ignore"):
            total = np.sum(1.0 / np.sqrt(np.maximum(terms, 0.0)), axis=0)
        return 1.0 / total
    lam_min_ub = low.min(axis=0) if ritz is None else ritz[:, 0]
    lam_max_lb = np.maximum(top, low.max(axis=0))
    if rows < params:  # interlacing (B1): lambda'_1 <= lambda_{r+1}; lambda'_m >= lambda_{m-r}
        if sign > 0:
            lam_min_ub = np.minimum(lam_min_ub, lam[rows])
        else:
            lam_max_lb = np.maximum(lam_max_lb, lam[params - 1 - rows])
    lam_min_ub = np.maximum(lam_min_ub, 0.0)
    lam_max_lb = np.where(lam_max_lb > 0.0, lam_max_lb, 1.0)
    if index == "O2":
        return np.sqrt(lam_min_ub / lam_max_lb)
    if index == "O3":
        return np.sqrt(lam_min_ub)
    return lam_min_ub / np.sqrt(lam_max_lb)


class _Spectral:
    """O2-O5 state: ``M`` only; additions and removals screened by the bounds (B1)-(B3)."""

    def __init__(self, pool: _Pool, settings: DetmaxSettings, index: str) -> None:
        self.pool = pool
        self.settings = settings
        self.index = index
        self.evaluations = 0

    def load(self, design: NDArray[np.intp]) -> None:
        self.info = self.pool.information(design)
        self.updates = 0

    @property
    def stale(self) -> bool:
        return self.updates >= self.settings.refresh_every

    def snapshot(self) -> _Saved:
        return _Saved(self.info.copy(), self.updates)

    def restore(self, saved: _Saved) -> None:
        self.info, self.updates = saved.info, saved.updates

    def commit(self, saved: _Saved) -> None:
        """The excursion from ``saved`` was accepted (nothing to keep)."""

    def update(self, candidate: int, sign: float) -> None:
        block = self.pool.gather(np.array([candidate]))[0]
        self.info += sign * (block.T @ block)
        self.updates += 1

    def exact(self, candidates: NDArray[np.intp], sign: float) -> NDArray[np.float64]:
        """Index of ``M + sign * J_i^T J_i`` for each candidate, by ``eigvalsh``."""
        block = self.pool.gather(candidates)
        updated = self.info + sign * (block.transpose(0, 2, 1) @ block)
        self.evaluations += candidates.shape[0]
        return _spectral_value(self.index, cast(NDArray[np.float64], np.linalg.eigvalsh(updated)))

    def _basis(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Eigenvalues and eigenvectors of ``M``, and the transposed eigenvectors of bound B2.

        Returns ``lam`` (m,), ascending and clipped at 0; ``vec`` (m, m); and
        ``basis_t``: the ``s`` smallest eigenvectors and the largest one for
        O2-O4, all ``m`` for O5, as rows.
        """
        lam, vec = np.linalg.eigh(self.info)
        params = self.pool.params
        sub = params if self.index == "O5" else min(self.settings.screen_subspace, params)
        basis = vec if sub == params else np.hstack([vec[:, :sub], vec[:, -1:]])
        return np.maximum(lam, 0.0), vec, np.ascontiguousarray(basis.T)

    def _refined(
        self, candidates: NDArray[np.intp], sign: float, lam: NDArray[np.float64], vec: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Bounds with the Ritz values on the ``s`` smallest eigenvectors (B3) added."""
        sub = min(self.settings.screen_subspace, self.pool.params)
        proj = self.pool.gather(candidates) @ vec  # (c, r, m)
        diag = np.einsum("cik,cik->kc", proj, proj)
        compressed = sign * np.einsum("cik,cil->ckl", proj[:, :, :sub], proj[:, :, :sub])
        compressed[:, np.arange(sub), np.arange(sub)] += lam[:sub]
        ritz = np.linalg.eigvalsh(compressed)
        return _spectral_bounds(self.index, lam, diag, self.pool.rows, sign, ritz)

    def best_addition(self, excluded: NDArray[np.bool_]) -> int | None:
        lam, vec, basis_t = self._basis()
        upper = np.empty(self.pool.size)
        for c, (a, b) in enumerate(self.pool.bounds):
            proj = self.pool.project(basis_t, c)
            diag = np.einsum("kic,kic->kc", proj, proj)
            upper[a:b] = _spectral_bounds(self.index, lam, diag, self.pool.rows, 1.0)
        upper[excluded] = -np.inf
        best, _ = _argmax_by_bounds(
            upper,
            lambda idx: self.exact(idx, 1.0),
            self.settings.screen_batch,
            self.settings.screen_growth,
            lambda idx: self._refined(idx, 1.0, lam, vec),
        )
        return best

    def best_removal(self, design: NDArray[np.intp]) -> int | None:
        lam, vec, basis_t = self._basis()
        proj = self.pool.gather(design) @ basis_t.T  # (n, r, s + 1)
        diag = np.einsum("nik,nik->kn", proj, proj)
        upper = _spectral_bounds(self.index, lam, diag, self.pool.rows, -1.0)
        best, _ = _argmax_by_bounds(
            upper,
            lambda pos: self.exact(design[pos], -1.0),
            self.settings.screen_batch,
            self.settings.screen_growth,
            lambda pos: self._refined(design[pos], -1.0, lam, vec),
        )
        return None if best is None else int(design[best])


class _TaskOptimal:
    r"""Index I state: ``M`` and ``C = (M + Pi)^-1``, updated by Woodbury; candidates' changes screened by a bound.

    With ``phi = tr(A C)`` (``A``: the target weight, ``Pi``: the prior precision),
    ``Q_i = J_i C J_i^T`` and ``T_i = J_i C A C J_i^T``, Woodbury gives for the
    addition (``s = +1``) or removal (``s = -1``) of ``i``

    .. math::  \phi' = \phi - s\, \mathrm{tr}((I + s Q_i)^{-1} T_i),

    so the best addition maximises ``tr((I + Q_i)^{-1} T_i)`` and the best removal
    minimises ``tr((I - Q_j)^{-1} T_j)``.  An update of ``a`` changes ``C`` by the
    rank-``r`` term ``-s u S^-1 u^T`` (``u = C J_a^T``, ``S = I + s J_a u``):
    ``O(m^2 r)``.  Removals need the ``n`` design points only.

    An addition bounds every candidate's change cheaply.  With ``C = L L^T``,
    ``X = J_i L`` and ``B = L^T A L = sum_k beta_k u_k u_k^T`` (descending ``beta``),
    the change is ``tr((I + X X^T)^-1 X B X^T) = tr(B P)`` with ``P = X^T (I + X
    X^T)^-1 X = I - (I + X^T X)^-1``, and ``u^T P u`` is at most both ``||X u||^2``
    (``(I + X X^T)^-1 ⪯ I``) and ``1`` (``P ⪯ I``).  So, with ``w_k = L u_k``,

    .. math::  \mathrm{change}_i \le \sum_{k \le s} \beta_k \min(\|J_i w_k\|^2, 1)
               + \min\big(\beta_{s+1} \lambda_{\max}(C) \|J_i\|_F^2,\ \textstyle\sum_{k > s} \beta_k\big),

    which is ``tr(T_i)`` where the candidate adds little information and at most
    ``sum_k beta_k`` where it adds much (noise-weighted rows, many samples per
    pose).  ``s`` is the least count whose tail term is at most ``TAIL_SHARE`` of the
    best change of the previous addition (all ``m`` at the first): the spectrum of
    ``B`` falls steeply, so ``s`` is typically a third to a half of ``m``.  The ``s``
    projections come from one product of the pool with an ``m x s`` matrix
    (``O(N r m s)``), each rounded up by Higham's bound.  ``Q_i``, ``T_i`` and the
    solve are computed only for the candidates whose bound beats the best exact change.
    """

    TAIL_SHARE: Final[float] = 0.05
    """The bound's tail term at most this share of the previous best change (a speed setting; no choice depends on it)."""

    def __init__(self, pool: _Pool, settings: DetmaxSettings, target: NDArray[np.float64], prior: NDArray[np.float64]) -> None:
        self.pool = pool
        self.settings = settings
        self.target = target
        self.prior = prior
        self.evaluations = 0
        self._cached: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float] | None = None
        self._previous_best = 0.0
        self._frobenius = np.sum(pool.row_norms.astype(np.float64) ** 2, axis=1)  # ||J_i||_F^2, rounded up
        self._root_frobenius = np.sqrt(self._frobenius)
        self._scaled: tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]] | None = None
        self._largest_norm = float(np.max(self._frobenius))

    def load(self, design: NDArray[np.intp]) -> None:
        """Recompute ``M`` and ``C`` from ``design``."""
        self.info = self.pool.information(design)
        inverse = cast(NDArray[np.float64], np.linalg.inv(self.info + np.diag(self.prior)))  # numpy's stubs widen float64
        self.cov = 0.5 * (inverse + inverse.T)
        self.updates = 0
        self._cached = None

    @property
    def stale(self) -> bool:
        return self.updates >= self.settings.refresh_every

    def snapshot(self) -> _Saved:
        saved = _Saved(self.info.copy(), self.updates)
        saved.task_state = (self.cov.copy(),)
        return saved

    def restore(self, saved: _Saved) -> None:
        self.info, self.updates = saved.info, saved.updates
        self.cov = saved.task_state[0]
        self._cached = None

    def commit(self, saved: _Saved) -> None:
        """The excursion from ``saved`` was accepted (nothing to keep)."""

    def _factors(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
        """``L`` (``C = L L^T``), ``H = L U B^½`` (``C A C = H H^T``), the directions ``W = L U``, the ``beta_k`` (descending) and ``lambda_max(C)``.

        By ``eigh``, computed once per state of ``C``.
        """
        if self._cached is None:
            lam, vec = np.linalg.eigh(0.5 * (self.cov + self.cov.T))
            lam = np.maximum(lam, 0.0)
            chol = cast(NDArray[np.float64], vec * np.sqrt(lam))
            weighted = chol.T @ self.target @ chol
            beta, basis = np.linalg.eigh(0.5 * (weighted + weighted.T))
            beta, basis = np.maximum(beta[::-1], 0.0), basis[:, ::-1]
            directions = chol @ basis
            self._cached = (chol, cast(NDArray[np.float64], directions * np.sqrt(beta)), directions, beta, float(lam[-1]))
        return self._cached

    def _change(self, candidates: NDArray[np.intp], sign: float) -> NDArray[np.float64]:
        """``tr((I + sign Q_i)^-1 T_i)`` from scratch; ``nan`` where ``I + sign Q_i`` is not positive definite."""
        chol, root, _, _, _ = self._factors()
        rows = self.pool.rows
        out = np.full(candidates.shape[0], np.nan)
        self.evaluations += candidates.shape[0]
        for start in range(0, candidates.shape[0], self.settings.chunk_size):
            part = candidates[start : start + self.settings.chunk_size]
            block = self.pool.gather(part)
            white, tasked = block @ chol, block @ root
            system = np.eye(rows) + sign * (white @ white.transpose(0, 2, 1))
            task = tasked @ tasked.transpose(0, 2, 1)
            if sign > 0:  # I + Q_i with Q_i positive semi-definite: always definite
                out[start : start + part.shape[0]] = np.einsum("cii->c", np.linalg.solve(system, task))
                continue
            with np.errstate(invalid="ignore"):
                definite = np.all(np.linalg.eigvalsh(system) > self.settings.singular_rtol, axis=1)
            if np.any(definite):
                solved = np.linalg.solve(system[definite], task[definite])
                out[start : start + part.shape[0]][definite] = np.einsum("cii->c", solved)
        return out

    def _change_bounds(self) -> NDArray[np.float64]:
        """Upper bounds of every candidate's addition change, shape ``(N,)`` (class notes): ``s`` directions, the tail in closed form.

        The projections ``x_k = J_i w_k`` come from one float32 product of the
        pool's blocks with their columns divided by the pool's column RMS ``d``
        (:meth:`_scaled_pool`), and ``d * w_k``: the same products, but ``C`` spans
        the prior's variances and the data's, and without that scaling
        ``||J_i|| ||w_k||`` would exceed ``||x_k||`` by far more than float32's
        precision (its rounding bound would loosen most candidates' bounds; with
        it, the MedRUE's index-I bound lets through 0.9% of the pool instead of
        0.8% in float64).  A float32 pool (a large one) is projected in float64 as
        it is.  The rounding, ``e_ik = gamma_{m+2} ||J_i / d||_F ||d w_k||``
        (Higham, inputs rounded), enters as ``min((||x'_k|| + e_ik)^2, 1) <=
        min(||x'_k||^2, 1) + 2 e_ik + e_ik^2``: one term per candidate, no square
        root per projection.
        """
        _, _, directions, beta, largest = self._factors()
        tails = np.concatenate([np.cumsum(beta[::-1])[::-1], [0.0]])  # tails[s] = sum_{k >= s} beta_k
        if self._previous_best > 0.0:
            tail_terms = np.minimum(np.append(beta, 0.0) * largest * self._largest_norm, tails)
            kept = int(np.argmax(tail_terms <= self.TAIL_SHARE * self._previous_best))
        else:
            kept = beta.shape[0]
        tail_beta = float(beta[kept]) if kept < beta.shape[0] else 0.0
        upper = np.minimum(tail_beta * largest * self._frobenius, tails[kept])
        if kept == 0:
            return upper
        rows, params = self.pool.rows, self.pool.params
        scaled = self._scaled_pool()
        if scaled is None:  # float32 blocks: project their float64 values
            blocks: NDArray[np.floating] = self.pool.blocks
            leading = np.ascontiguousarray(directions[:, :kept])  # (m, s)
            terms = (params + 2) * np.finfo(np.float64).eps / 2
            root_frobenius, frobenius, relative = self._root_frobenius, self._frobenius, 1e-12
            dtype: type[np.floating] = np.float64
        else:
            blocks, root_frobenius, column_scale = scaled
            leading = directions[:, :kept] * column_scale[:, None]  # (J_i / d)(d w_k) = J_i w_k
            terms = (params + 2) * FLOAT32_UNIT
            frobenius, relative = root_frobenius**2, 1e-6  # float32 sums of r squares: relative error < gamma_r
            dtype = np.float32
        rounding = terms / (1.0 - terms) * np.linalg.norm(leading, axis=0) * (1.0 + 1e-6)  # e_ik = rounding_k ||row block||_F
        upper += 2.0 * root_frobenius * float(beta[:kept] @ rounding) + frobenius * float(beta[:kept] @ rounding**2)
        leading = np.ascontiguousarray(leading, dtype=dtype)
        product = np.empty(self.pool.pass_step * rows * kept, dtype=dtype)  # one buffer for every chunk's projections
        for a, b in self.pool.pass_bounds:
            count = b - a
            chunk = np.asarray(blocks[a:b], dtype=dtype).reshape(-1, params)
            projected = np.matmul(chunk, leading, out=product[: count * rows * kept].reshape(count * rows, kept)).reshape(count, rows, kept)
            squares = np.einsum("crk,crk->ck", projected, projected).astype(np.float64)  # ||J_i w_k||^2
            np.minimum(squares, 1.0, out=squares)
            upper[a:b] += (1.0 + relative) * (squares @ beta[:kept])
        return upper

    def _scaled_pool(self) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]] | None:
        """The float64 pool's blocks with columns divided by their RMS ``d``, in float32, ``||J_i / d||_F`` rounded up, and ``d``; None for a float32 pool.

        Made on first use (half the pool's memory), for :meth:`_change_bounds`.
        """
        if self.pool.blocks.dtype != np.float64:
            return None
        if self._scaled is None:
            scale = np.sqrt(self.pool.column_squares() / self.pool.size)
            scale = np.where(scale > 0.0, scale, 1.0)
            scaled = np.empty(self.pool.blocks.shape, dtype=np.float32)
            norms = np.empty(self.pool.size)
            for a, b in self.pool.pass_bounds:
                scaled[a:b] = self.pool.blocks[a:b] / scale
                values = scaled[a:b].reshape(b - a, -1)
                norms[a:b] = np.sqrt(np.einsum("ij,ij->i", values, values, dtype=np.float64)) * (1.0 + 1e-6)
            self._scaled = (scaled, norms, scale)
        return self._scaled

    def best_addition(self, excluded: NDArray[np.bool_]) -> int | None:
        """Candidate maximising ``tr((I + Q_i)^-1 T_i)``, screened by :meth:`_change_bounds`."""
        upper = self._change_bounds()
        upper[excluded] = -np.inf
        seen = [0.0]

        def changes(candidates: NDArray[np.intp]) -> NDArray[np.float64]:
            values = self._change(candidates, 1.0)
            seen.append(float(np.max(values)))
            return values

        best, _ = _argmax_by_bounds(upper * math.exp(LOG_BOUND_SAFETY), changes, self.settings.screen_batch, self.settings.screen_growth)
        self._previous_best = max(seen)
        return best

    def best_removal(self, design: NDArray[np.intp]) -> int | None:
        losses = np.nan_to_num(self._change(design, -1.0), nan=np.inf)
        pos = int(np.argmin(losses))
        return None if not np.isfinite(losses[pos]) else int(design[pos])

    def update(self, candidate: int, sign: float) -> None:
        """Add (``sign = +1``) or remove (``sign = -1``) ``candidate``: a rank-``r`` Woodbury update of ``C``."""
        block = self.pool.gather(np.array([candidate]))[0]
        u = self.cov @ block.T  # (m, r)
        inverse = np.linalg.inv(np.eye(self.pool.rows) + sign * (block @ u))  # S^-1
        self.cov = self.cov - sign * (u @ inverse @ u.T)
        self.info += sign * (block.T @ block)
        self.updates += 1
        self._cached = None


# ------------------------------------------------------------------ driver


def _score(
    pool: _Pool, index: str, design: NDArray[np.intp], singular_rtol: float, task: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
) -> float:
    """``log`` of the index of ``design`` (for I: ``-log phi``), from scratch; ``-inf`` if its ``M`` is singular."""
    info = pool.information(design)
    lam = cast(NDArray[np.float64], np.linalg.eigvalsh(info))  # numpy's stubs widen float64 to floating
    if lam[0] <= singular_rtol * lam[-1]:
        return -np.inf
    if index in TASK_INDEX_NAMES:
        target, prior = cast(tuple[NDArray[np.float64], NDArray[np.float64]], task)
        return -math.log(float(np.trace(np.linalg.solve(info + np.diag(prior), target))))
    if index == "O1":
        return float(np.sum(np.log(lam)) / (2 * pool.params) - 0.5 * math.log(design.shape[0]))
    return float(math.log(_spectral_value(index, lam)))


def _value(index: str, score: float) -> float:
    """The reported index value of a ``_score``: the index, or for I and I_orient ``sqrt(phi)``."""
    return math.exp(-0.5 * score) if index in TASK_INDEX_NAMES else math.exp(score)


def _check_task(
    target: ArrayLike | None, prior: ArrayLike | None, blocks: NDArray[np.floating], settings: DetmaxSettings
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Index I's ``A`` (m, m) and ``Pi`` (m,), validated."""
    params = blocks.shape[2]
    if target is None:
        raise ValueError("index 'I' needs target: the (m, m) weight A of the task quantity")
    weight = np.asarray(target, dtype=float)
    if weight.shape != (params, params) or not np.all(np.isfinite(weight)):
        raise ValueError(f"target must be a finite ({params}, {params}) matrix; got shape {weight.shape}")
    weight = 0.5 * (weight + weight.T)
    if np.linalg.eigvalsh(weight)[-1] <= 0.0:
        raise ValueError("target must be positive semi-definite and non-zero")
    if prior is None:
        precision = settings.ridge * _Pool(blocks, settings.chunk_size).column_squares() / blocks.shape[0]
    else:
        precision = np.asarray(prior, dtype=float)
    if precision.shape != (params,) or not np.all(np.isfinite(precision)) or np.any(precision < 0.0):
        raise ValueError(f"prior must be a finite, non-negative ({params},) precision; got shape {precision.shape}")
    return weight, precision


def _check_blocks(blocks: ArrayLike, chunk_size: int) -> NDArray[np.floating]:
    """``blocks`` as a float64 array, or as given if it is float32 (kept without a copy)."""
    arr = blocks if isinstance(blocks, np.ndarray) and blocks.dtype == np.float32 else np.asarray(blocks, dtype=float)
    if arr.ndim != 3:
        raise ValueError(f"blocks must have shape (N, r, m); got ndim={arr.ndim}, shape {arr.shape}")
    if min(arr.shape) == 0:
        raise ValueError(f"blocks must have N, r, m >= 1; got shape {arr.shape}")
    for start in range(0, arr.shape[0], chunk_size):  # chunked: no pool-sized temporary
        if not np.all(np.isfinite(arr[start : start + chunk_size])):
            raise ValueError("blocks must be finite; they contain NaN or inf")
    return arr


NULL_ROW_TOLERANCE: Final[float] = 1e-8
"""A block's left null vector ``u`` counts as one where ``||u^T J_i|| <= NULL_ROW_TOLERANCE ||J_i||_F``
(:func:`informative_rows`): dropping that row changes ``J_i^T J_i`` by at most 10⁻¹⁶ of its
size, the rounding of float64."""

NULL_ROW_CHUNK: Final[int] = 2048
"""Blocks reduced together by :func:`informative_rows` (at most ``chunk_size``): their temporaries stay in cache."""

NULL_ROW_PROBE: Final[int] = 64
"""Blocks checked for a left null vector before the whole pool is (most pools either all have one or do not)."""

_NULL_START: Final = np.array([0.9, -0.6, 0.7, 0.4, -0.8, 0.5])
"""The start vector of the inverse iteration (any fixed vector with no special direction)."""


def _solve_positive_definite(matrices: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x_c = A_c^-1 b`` for many small positive definite ``A_c`` (``matrices[:, :, c]``, shape ``(r, r, c)``): ``(r, c)``.

    Cholesky factorisation (:func:`_cholesky_stack`) and the two triangular
    solves, vectorised over the ``c`` matrices (for ``r = 6``, about ten times
    faster than :func:`numpy.linalg.solve`, which calls LAPACK once per
    matrix); NaN for a matrix that is not positive definite.
    """
    rows, count = matrices.shape[0], matrices.shape[2]
    lower, _, positive = _cholesky_stack(lambda i, j: matrices[i, j], rows, count)
    forward = np.empty((rows, count))
    for i in range(rows):
        forward[i] = (rhs[i] - np.einsum("kc,kc->c", lower[i, :i], forward[:i])) / lower[i, i]
    solution = np.empty((rows, count))
    for i in reversed(range(rows)):
        solution[i] = (forward[i] - np.einsum("kc,kc->c", lower[i + 1 :, i], solution[i + 1 :])) / lower[i, i]
    solution[:, ~positive] = np.nan
    return solution


def _reflect_null_row(blocks: NDArray[np.float64], out: NDArray[np.float64]) -> bool:
    """Write the informative rows of ``blocks`` ``(c, r, m)`` to ``out`` ``(c, r - 1, m)``; whether every block has a null vector.

    The null vector ``u_i`` of ``J_i J_i^T`` (``r x r``) by one step of inverse
    iteration with the shift ``1e-15 tr(J_i J_i^T)`` (the other eigenvalues of a
    gravity-wrench block are above 10⁻² of the largest, so the step leaves about
    10⁻¹³ of them: measured on the MedRUE's pool, ``||u^T J_i||`` at most 10⁻¹² of
    ``||J_i||_F``); the Householder reflection ``H_i`` that maps ``u_i`` to
    ``-+e_r`` is orthogonal, so ``(H_i J_i)^T (H_i J_i) = J_i^T J_i``, and its last row
    ``u_i^T J_i`` is checked against :data:`NULL_ROW_TOLERANCE`.
    """
    rows = blocks.shape[1]
    gram = np.ascontiguousarray(np.matmul(blocks, blocks.transpose(0, 2, 1)).transpose(1, 2, 0))  # (r, r, c)
    trace = np.einsum("iic->c", gram)
    shift = np.where(trace > 0.0, 1e-15 * trace, 1.0)  # a zero block: any u
    for i in range(rows):
        gram[i, i] += shift
    u = _solve_positive_definite(gram, np.resize(_NULL_START, rows)).T
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u[:, -1] += np.where(u[:, -1] >= 0.0, 1.0, -1.0)  # v: H = I - 2 v v^T / v^T v maps u to -+e_r
    scaled = u * (2.0 / np.einsum("na,na->n", u, u))[:, None]
    projection = np.matmul(u[:, None, :], blocks)  # (c, 1, m): v^T J_i
    np.subtract(blocks[:, :-1], scaled[:, :-1, None] * projection, out=out)
    last = blocks[:, -1] - scaled[:, -1:] * projection[:, 0]
    return bool(np.all(np.einsum("nk,nk->n", last, last) <= NULL_ROW_TOLERANCE**2 * np.einsum("nak,nak->n", blocks, blocks)))


def informative_rows(blocks: NDArray[np.floating], chunk_size: int = DetmaxSettings().chunk_size) -> NDArray[np.floating]:
    """Float64 blocks ``(N, r, m)`` with one row fewer when every block has a left null vector; else ``blocks``.

    :func:`select_configurations` and :func:`greedy_order` call it on their
    ``blocks``; a caller that runs DETMAX many times on the same blocks (the
    sizing curve of ``plan --target-accuracy``) passes them through it once.
    The blocks it returns have no null vector left, so the call DETMAX makes
    on them returns them as they are at once (it checks the first
    :data:`NULL_ROW_PROBE` blocks).

    A gravity wrench has ``F . T = 0`` (the torque of the weight about the sensor
    is perpendicular to it) whatever the parameters, so ``[T; F]^T J_i = 0`` for
    every block of its Jacobian: each block has rank 5 of 6.  Its ``r - 1``
    informative rows (:func:`_reflect_null_row`) have the same ``J_i^T J_i``, so every
    index, bound and choice is that of the full blocks, to rounding, with a sixth
    less arithmetic (about 1.3x faster on the MedRUE's pool).  Blocks without one
    (a sensor-bias column, random blocks) are used as they are, and so is a
    float32 pool: its rounding leaves about 10⁻⁷ in the sixth direction, and a
    reduced copy would add five sixths of its memory to a pool kept in float32
    because it is large (measured on 10⁶ MedRUE poses: 1.45 GB peak instead of
    0.95 GB, for about 3.5 s of 30; on 10⁶ UR5e poses, ``wrenchcal select``
    alternated with and without it: 30.4 and 33.7 s against 32.2 and 31.1 s, for
    1.15 GB peak instead of 0.80 GB).
    """
    size, rows, params = blocks.shape
    if blocks.dtype != np.float64 or rows < 2:
        return blocks
    with np.errstate(all="ignore"):  # an overflow (entries near 1e154) gives NaN: a failed check, the full rows
        probe = np.ascontiguousarray(blocks[:NULL_ROW_PROBE], dtype=np.float64)
        if not _reflect_null_row(probe, np.empty((probe.shape[0], rows - 1, params))):
            return blocks
        out = np.empty((size, rows - 1, params))
        step = min(chunk_size, NULL_ROW_CHUNK)
        for start in range(0, size, step):
            # C order whatever the caller's layout (a pool's fresh blocks are parameter-major views, the
            # cache's are C arrays): the products then round alike, and cold and warm runs agree bit for bit
            if not _reflect_null_row(np.ascontiguousarray(blocks[start : start + step], dtype=np.float64), out[start : start + step]):
                return blocks
    return out


def _check_n(n: object, shape: tuple[int, ...]) -> int:
    """``n`` as an int in ``[ceil(m / r), N]`` for blocks of ``shape`` ``(N, r, m)``."""
    size, rows, params = shape
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"n must be an integer; got {type(n).__name__}")
    n = int(n)
    if n < 1 or n > size:
        raise ValueError(f"n must be in [1, N={size}] (candidates in the pool); got n={n}")
    if n * rows < params:
        raise ValueError(
            f"n={n} configurations give n*r={n * rows} wrench rows for m={params} parameters; "
            f"at least {-(-params // rows)} configurations are needed"
        )
    return n


def _check_start(start_indices: ArrayLike, n: int, size: int) -> NDArray[np.intp]:
    """``start_indices`` as ``n`` distinct pool rows (ValueError otherwise)."""
    start = np.asarray(start_indices)
    if start.ndim != 1 or start.shape[0] != n or not np.issubdtype(start.dtype, np.integer):
        raise ValueError(f"start_indices must be {n} integers (rows of the pool); got shape {start.shape}, dtype {start.dtype}")
    if start.min() < 0 or start.max() >= size or np.unique(start).shape[0] != n:
        raise ValueError(f"start_indices must be {n} distinct rows in [0, {size})")
    return start.astype(np.intp)


def greedy_order(blocks: ArrayLike, n: int, settings: DetmaxSettings = DetmaxSettings()) -> NDArray[np.intp]:
    """The greedy start of :func:`select_configurations`: its ``n`` choices, in the order of choice.

    It depends on the blocks and ``settings.ridge`` only, so a caller can keep it
    and pass it back as ``start_indices`` (``wrenchcal.cache.greedy_order`` does).

    Parameters
    ----------
    blocks : array_like, shape (N, r, m)
        As for :func:`select_configurations`.
    n : int
        Number of configurations, ``ceil(m / r) <= n <= N``.
    settings : DetmaxSettings, optional

    Returns
    -------
    numpy.ndarray of int, shape (n,)
        Rows of ``blocks``, in the order the greedy start chose them.

    Raises
    ------
    ValueError
        As :func:`select_configurations` for bad ``blocks`` or ``n``, or when the
        pool has an all-zero parameter column.
    """
    arr = _check_blocks(blocks, settings.chunk_size)
    n = _check_n(n, arr.shape)
    order, _, _ = _greedy_start(_Pool(informative_rows(arr, settings.chunk_size), settings.chunk_size), n, settings)
    return order


def select_configurations(
    blocks: ArrayLike,
    n: int,
    index: str = "O1",
    *,
    rng: np.random.Generator | None = None,
    settings: DetmaxSettings = DetmaxSettings(),
    progress: ProgressCallback | None = None,
    target: ArrayLike | None = None,
    prior: ArrayLike | None = None,
    start_indices: ArrayLike | None = None,
) -> SelectionResult:
    """Choose ``n`` of ``N`` candidate configurations maximising an observability index.

    Parameters
    ----------
    blocks : array_like, shape (N, r, m)
        Column-scaled Jacobian block of each candidate (``r`` wrench rows
        ``[Fx, Fy, Fz, Tx, Ty, Tz]``, ``m`` identifiable parameters).  All blocks
        must share one column scaling (see the module notes); O1's choice does
        not depend on it.  A float32 array is used as it is (half the memory of
        a large pool); every computation is in float64 on its values.
    n : int
        Number of configurations to choose, with ``ceil(m / r) <= n <= N``.
    index : str, optional
        ``"O1"`` (default, paper Eq. 25), ``"O2"``, ``"O3"``, ``"O4"``, ``"O5"``, or
        ``"I"``: minimise ``phi = tr(A (M + Pi)^-1)``, the mean predicted variance
        of a task quantity (``A = target``), from the greedy log-det start; its
        ``history`` holds ``sqrt(phi)`` (non-increasing) and ``value`` the final one.
        ``"I_orient"``: the same criterion, for a weight built from the TCP's
        angular Jacobian (:func:`wrenchcal.jacobian.orientation_task_weight`).
    rng : numpy.random.Generator, optional
        Required for ``settings.start == "random"``; unused otherwise (the
        greedy start and DETMAX are deterministic).
    settings : DetmaxSettings, optional
    progress : callable, optional
        ``progress(iteration, value)`` after the start (iteration 0) and after
        every excursion, with the index value of the current design.
    target : array_like, shape (m, m), optional
        Index I or I_orient (required there): the symmetric positive semi-definite weight
        ``A`` in the blocks' scaled parameters, e.g. the mean of ``P^T P`` over a
        target set (``P``: the TCP position Jacobian with respect to the
        identifiable parameters, columns divided by the blocks' scale).
    prior : array_like, shape (m,), optional
        Index I: diagonal prior precision ``Pi`` in the same units (default:
        ``ridge * diag(M_pool) / N``, the greedy start's ridge; a tolerance prior
        can be passed instead).
    start_indices : array_like of int, shape (n,), optional
        The start design, ``n`` distinct rows of ``blocks``, instead of
        ``settings.start``: normally :func:`greedy_order`'s, kept from an earlier
        run (the pool cache keeps it), which gives the same result as the greedy
        start computed afresh, without its cost.

    Returns
    -------
    SelectionResult

    Raises
    ------
    ValueError
        If ``blocks`` is not a finite 3-D array; ``n`` is not an integer in
        ``[ceil(m / r), N]``; ``index`` is unknown; ``rng`` is missing or not a
        Generator for a random start; ``start_indices`` are not ``n`` distinct
        rows; or the start design is singular (the pool has rank < m, or ``n``
        is too small for it).
    """
    arr = _check_blocks(blocks, settings.chunk_size)
    size, rows, params = arr.shape
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator or None; got {type(rng).__name__}")
    n = _check_n(n, arr.shape)
    if index not in DESIGN_INDEX_NAMES:
        raise ValueError(f"index must be one of {DESIGN_INDEX_NAMES}; got {index!r}")
    task: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    if index in TASK_INDEX_NAMES:
        task = _check_task(target, prior, arr, settings)

    pool = _Pool(informative_rows(arr, settings.chunk_size), settings.chunk_size)
    bounds: _GainBounds | None = None
    if start_indices is not None:
        start, start_evaluations = _check_start(start_indices, n, size), 0
    elif settings.start == START_RANDOM:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(
                "rng must be a numpy.random.Generator when settings.start is 'random'; "
                f"got {type(rng).__name__}"
            )
        start, start_evaluations = rng.choice(size, size=n, replace=False).astype(np.intp), 0
    else:
        start, start_evaluations, bounds = _greedy_start(pool, n, settings)
    design = np.sort(start)
    best_score = _score(pool, index, design, settings.singular_rtol, task)
    if not np.isfinite(best_score):
        origin = "given" if start_indices is not None else settings.start
        raise ValueError(
            f"the {origin} start design of n={n} configurations has a singular information "
            "matrix: the pool's stacked blocks have rank < m (remove the non-identifiable "
            "parameters first), or n is too small"
            + (" (try start='greedy')" if start_indices is None and settings.start == START_RANDOM else "")
        )
    engine: _DOptimal | _Spectral | _TaskOptimal
    if index == "O1":
        engine = _DOptimal(pool, settings, bounds)
    elif task is not None:
        engine = _TaskOptimal(pool, settings, *task)
    else:
        engine = _Spectral(pool, settings, index)
    engine.load(design)
    in_design = np.zeros(size, dtype=bool)
    in_design[design] = True

    tolerance = math.log1p(settings.min_improvement)
    history = [_value(index, best_score)]
    lengths: list[int] = []
    accepted: list[bool] = []
    if progress is not None:
        progress(0, history[0])

    # The moves of an excursion's first phase (its k additions, or its k removals) depend
    # on the current design only (a rejected excursion restores the engine's state): each
    # is computed once per design and direction, and reused by the longer excursions
    # tried from the same design (the excursion of length k + 1 starts with those of k).
    first_phase: dict[bool, list[int | None]] = {True: [], False: []}

    def excursion(length: int, add_first: bool) -> NDArray[np.intp] | None:
        """Run one excursion on ``engine``/``in_design``; the new design or None if blocked."""
        current: list[int] = np.flatnonzero(in_design).tolist()
        for adding in (add_first, not add_first):
            known = first_phase[add_first] if adding == add_first else []
            for step in range(length):
                if step < len(known):
                    chosen = known[step]
                elif adding:
                    chosen = engine.best_addition(in_design)
                else:
                    chosen = engine.best_removal(np.array(current, dtype=np.intp))
                if adding == add_first and step == len(known):
                    known.append(chosen)
                if chosen is None:
                    return None
                if adding:
                    current.append(chosen)
                else:
                    current.remove(chosen)
                in_design[chosen] = adding
                engine.update(chosen, 1.0 if adding else -1.0)
        return np.sort(np.array(current, dtype=np.intp))

    length = 1
    stop_reason = STOP_MAX_EXCURSION
    while True:
        improved = False
        for add_first in (True, False):
            if len(lengths) >= settings.max_iterations:
                stop_reason = STOP_MAX_ITERATIONS
                break
            if engine.stale:
                engine.load(design)
            saved = engine.snapshot()
            trial = excursion(length, add_first)
            score = -np.inf if trial is None else _score(pool, index, trial, settings.singular_rtol, task)
            improved = score > best_score + tolerance
            if improved and trial is not None:  # a blocked excursion scores -inf: never an improvement
                design, best_score = trial, score
                first_phase[True].clear()
                first_phase[False].clear()
                engine.commit(saved)
            else:
                engine.restore(saved)
                in_design[:] = False
                in_design[design] = True
            lengths.append(length if add_first else -length)
            accepted.append(improved)
            history.append(_value(index, best_score))
            if progress is not None:
                progress(len(lengths), history[-1])
            if improved:
                break
        if stop_reason == STOP_MAX_ITERATIONS:
            break
        if improved:
            length = 1
        elif length >= settings.max_excursion:
            break
        else:
            length += 1

    return SelectionResult(
        indices=design,
        index=index,
        history=np.array(history),
        observability=indices_of_jacobian(pool.gather(design).reshape(-1, params), n),
        iterations=len(lengths),
        excursion_lengths=np.array(lengths, dtype=np.intp),
        accepted=np.array(accepted, dtype=bool),
        stop_reason=stop_reason,
        start_indices=np.sort(start),
        exact_evaluations=start_evaluations + engine.evaluations,
    )

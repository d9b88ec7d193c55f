"""Run independent tasks in this process, in a local process pool or on a Dask cluster.

:func:`map_tasks` is the one executor of wrenchcal's Monte Carlo loops (``sweep``,
``reproduce --monte-carlo K``). Results come back in the order of the tasks, never
in the order of completion, and every task carries what it needs (its seeds
included), so the results do not depend on where or in which order the tasks ran:

* ``workers=1`` and no scheduler: the tasks run one after another in this process;
* ``workers=N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` of ``N``
  processes started with ``spawn`` (no state inherited by ``fork``; the same on
  every platform). Workers ignore SIGINT: Ctrl-C reaches this process, which
  cancels the tasks not yet started and waits for the running ones; after SIGTERM
  (:class:`~wrenchcal.errors.Terminated`) the workers are stopped at once;
* ``scheduler="local"``: a ``dask.distributed.LocalCluster`` of ``workers``
  processes with one thread each;
* ``scheduler=ADDRESS`` (``tcp://host:8786``): the Dask cluster at that address;
  its workers need wrenchcal installed (and any robot file at the same path).

Dask is optional (``pip install wrenchcal[dask]``) and imported only when a
scheduler is named.

The ``shared`` argument is sent once per worker rather than with every task (a
robot, a pool): ``fn(shared, task)`` is called instead of ``fn(task)``.
"""

from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Callable, Sequence

from wrenchcal.errors import InputError, Terminated

#: The ``scheduler`` value that starts a Dask LocalCluster on this machine.
LOCAL_CLUSTER = "local"

#: What a missing Dask installation says.
DASK_MISSING = "Dask is not installed: pip install wrenchcal[dask] (or pip install 'dask[distributed]')"

#: ``on_done(position)``: called in this process as each task finishes, with its position in ``tasks``.
DoneCallback = Callable[[int], None]

#: ``(has_shared, shared)`` of this worker process, set by :func:`_init_worker`.
_WORKER_SHARED: tuple[bool, Any] = (False, None)


def _call(fn: Callable[..., Any], has_shared: bool, shared: Any, task: Any) -> Any:
    return fn(shared, task) if has_shared else fn(task)


def _init_worker(has_shared: bool, shared: Any) -> None:
    """Process-pool initializer: ignore Ctrl-C (the parent handles it) and keep ``shared`` for every task."""
    global _WORKER_SHARED
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_SHARED = (has_shared, shared)


def _run_in_worker(fn: Callable[..., Any], task: Any) -> Any:
    return _call(fn, *_WORKER_SHARED, task)


def check_executor(workers: int, scheduler: str | None) -> None:
    """Refuse a bad combination of ``workers`` and ``scheduler`` (:class:`InputError` naming the CLI options).

    ``workers`` must be ``>= 1``; with a scheduler address (not ``"local"``) the
    cluster decides its workers, so ``workers`` must stay 1; a scheduler needs
    Dask installed.
    """
    if workers < 1:
        raise InputError(f"--workers: must be at least 1, got {workers}")
    if scheduler is None:
        return
    if not scheduler.strip():
        raise InputError("--scheduler: empty address (tcp://host:8786, or local for a LocalCluster of --workers processes)")
    if scheduler != LOCAL_CLUSTER and workers != 1:
        raise InputError(f"--workers {workers} with --scheduler {scheduler}: the cluster decides its workers (--workers goes with --scheduler local or with no scheduler)")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError(f"--scheduler {scheduler}: {DASK_MISSING}") from None


def map_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[Any],
    workers: int = 1,
    scheduler: str | None = None,
    *,
    shared: Any = None,
    has_shared: bool | None = None,
    on_done: DoneCallback | None = None,
) -> list[Any]:
    """``[fn(task) for task in tasks]`` (``fn(shared, task)`` when ``shared`` is given), possibly in parallel.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    tasks : sequence
        Picklable task descriptions, each complete (seeds included).
    workers : int
        Processes: 1 runs in this process; ``N > 1`` a spawn process pool; with
        ``scheduler="local"`` the size of the LocalCluster.
    scheduler : str, optional
        ``"local"`` (a Dask LocalCluster) or the address of a Dask scheduler.
    shared : object, optional
        Sent once to every worker and passed as ``fn``'s first argument.
    has_shared : bool, optional
        Whether ``fn`` takes ``shared`` first; default: when ``shared`` is not None.
    on_done : callable, optional
        ``on_done(position)`` as each task finishes (in completion order).

    Returns
    -------
    list
        The results, in the order of ``tasks``.

    Raises
    ------
    InputError
        For bad ``workers``/``scheduler`` (:func:`check_executor`) or a scheduler
        that cannot be reached.
    Exception
        The first exception a task raised (the other tasks are cancelled).
    """
    check_executor(workers, scheduler)
    tasks = list(tasks)
    with_shared = shared is not None if has_shared is None else has_shared
    if scheduler is not None:
        return _map_dask(fn, tasks, workers, scheduler, with_shared, shared, on_done)
    if workers == 1 or len(tasks) <= 1:
        results = []
        for position, task in enumerate(tasks):
            results.append(_call(fn, with_shared, shared, task))
            if on_done is not None:
                on_done(position)
        return results
    return _map_pool(fn, tasks, workers, with_shared, shared, on_done)


def _map_pool(fn: Callable[..., Any], tasks: list[Any], workers: int, has_shared: bool, shared: Any, on_done: DoneCallback | None) -> list[Any]:
    results: list[Any] = [None] * len(tasks)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context, initializer=_init_worker, initargs=(has_shared, shared))
    try:
        pending: dict[Future[Any], int] = {pool.submit(_run_in_worker, fn, task): position for position, task in enumerate(tasks)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                position = pending.pop(future)
                results[position] = future.result()  # a task's exception propagates here
                if on_done is not None:
                    on_done(position)
    except Terminated:
        for worker in multiprocessing.active_children():  # SIGTERM: stop now, the running tasks included
            worker.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # Ctrl-C or a failed task: drop what has not started
        raise
    pool.shutdown(wait=True)
    return results


def _map_dask(
    fn: Callable[..., Any], tasks: list[Any], workers: int, scheduler: str, has_shared: bool, shared: Any, on_done: DoneCallback | None
) -> list[Any]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler == LOCAL_CLUSTER:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise InputError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    try:
        shared_data = client.scatter(shared, broadcast=True) if has_shared else None
        futures = [client.submit(_call, fn, has_shared, shared_data, task, pure=False) for task in tasks]
        position_of = {future.key: position for position, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                if future.status == "error":
                    future.result()  # raises the task's exception
                if on_done is not None:
                    on_done(position_of[future.key])
            return client.gather(futures)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

"""Benchmark of DETMAX configuration selection (wrenchcal.design).

Prints the machine's core count, the time of O1 DETMAX and of each of O2-O5,
the final log det against two greedy-plus-exchange baselines, the time of one
iteration of a naive SVD-per-candidate DETMAX measured on the same pool (with
the speed ratio), and the time and peak memory of O1 DETMAX as the pool grows.
The ``design.py`` of an earlier commit (``--baseline``, default the last one
before the bound-screened O1 of issue 12) is loaded from git and timed in the
same run on the same pools: old vs new, as ratios, and whether the designs are
identical.  ``--pipeline N`` also measures, in a fresh process, the time and peak
memory of a real pool of ``N`` MedRUE configurations: generation, Jacobian and
identifiability (:func:`wrenchcal.jacobian.analyse_pool`), O1 selection.

    python benchmarks/bench_design.py [--n-pool 40000] [--n 100] [--m 29]
                                      [--seed 0] [--scale-to 1000000] [--quick]
                                      [--baseline REV] [--baseline-max 200000]
                                      [--pipeline 1000000]

The candidate blocks are synthetic (:func:`make_blocks`, the single place to
swap in a real robot pool).  Wall-clock times depend on what else runs on the
machine: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wrenchcal.design import DetmaxSettings, SelectionResult, select_configurations
from wrenchcal.observability import INDEX_NAMES, indices_of_jacobian

WRENCH_ROWS = 6
GRAVITY = 9.81  # m/s^2
TOOL_MASS = 0.365  # kg (DESIGN.md decision 1)
LEVER = np.array([0.01, 0.02, 0.08])  # m, p_G - p_S of the synthetic tool
GENERATION_CHUNK = 100_000  # candidates generated at a time (bounds memory)
BASELINE = "036389e6f9eb244aa741220043a85b9ef3f503b9"  # design.py before the bound-screened O1 (issue 12)


@dataclass(frozen=True)
class Timed:
    """A result with its wall-clock time (s)."""

    result: SelectionResult
    seconds: float


def make_blocks(n_pool: int, m: int, rng: np.random.Generator, n_angles: int = 5, n_features: int = 16) -> np.ndarray:
    """Synthetic column-scaled wrench Jacobian blocks, shape ``(n_pool, 6, m)``.

    Each candidate is ``n_angles`` random joint angles ``q``.  The tool weight in
    the sensor frame is ``f = R(q)^T [0, 0, -m_tool g]`` (``R`` from the first three
    angles), and parameter ``j`` acts like a small rotation ``omega_j(q)`` of the
    gravity direction plus a lever change ``delta_j(q)``, both smooth random maps
    of ``q`` (random Fourier features), so that

        dF_j = f x omega_j(q),   dT_j = d x dF_j + delta_j(q) x f

    with the fixed lever ``d = p_G - p_S``.  The torque rows are thus correlated
    with the force rows, and neighbouring configurations have similar blocks, as
    in a real pool.  Columns are scaled to unit RMS block norm over the pool
    (paper Eq. 27's ``D_j / sqrt(N)``, as ``wrenchcal.jacobian.scaled_blocks``).

    To benchmark a real robot, replace the body by the pool's scaled blocks of
    the identifiable parameters (``wrenchcal.study.analyse_pool``).
    """
    freq = rng.integers(-1, 2, size=(n_features, n_angles))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n_features)
    decay = 1.0 / np.sqrt(1.0 + np.abs(freq).sum(axis=1))[:, None]
    omega_map = rng.standard_normal((n_features, 3 * m)) * decay
    delta_map = 0.05 * rng.standard_normal((n_features, 3 * m)) * decay
    blocks = np.empty((n_pool, WRENCH_ROWS, m))
    for start in range(0, n_pool, GENERATION_CHUNK):
        count = min(GENERATION_CHUNK, n_pool - start)
        q = rng.uniform(-np.pi / 2, np.pi / 2, size=(count, n_angles))
        features = np.cos(q @ freq.T + phase)
        f = TOOL_MASS * GRAVITY * _gravity_direction(q[:, :3])
        omega = (features @ omega_map).reshape(count, m, 3)
        delta = (features @ delta_map).reshape(count, m, 3)
        d_force = np.cross(f[:, None, :], omega)
        d_torque = np.cross(LEVER, d_force) + np.cross(delta, f[:, None, :])
        blocks[start : start + count] = np.concatenate([d_force, d_torque], axis=2).transpose(0, 2, 1)
    blocks /= np.sqrt(np.einsum("nij,nij->j", blocks, blocks) / n_pool)
    return blocks


def _gravity_direction(angles: np.ndarray) -> np.ndarray:
    """``(Rz(a) Ry(b) Rx(c))^T [0, 0, -1]`` for rows ``(a, b, c)``, shape ``(N, 3)``."""
    b, c = angles[:, 1], angles[:, 2]
    return -np.column_stack([-np.sin(b), np.cos(b) * np.sin(c), np.cos(b) * np.cos(c)])


def logdet(blocks: np.ndarray, rows: np.ndarray) -> float:
    stacked = blocks[rows].reshape(-1, blocks.shape[2])
    return float(np.linalg.slogdet(stacked.T @ stacked)[1])


def timed(call: Callable[[], SelectionResult], repeat: int = 1) -> Timed:
    """Run ``call`` ``repeat`` times; the last result with the shortest wall-clock time."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        result = call()
        best = min(best, time.perf_counter() - start)
    return Timed(result, best)


def fedorov_exchange(blocks: np.ndarray, start: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, int]:
    """Greedy start + modified Fedorov point exchange, written plainly (independent of design.py).

    For each design point in turn, it is swapped with the candidate that most
    increases log det M, if any does (by more than ``tol``); passes repeat until
    one makes no swap.  Returns the design and the number of passes.
    """
    design = list(start)
    size, _, params = blocks.shape
    passes, improved = 0, True
    while improved:
        improved, passes = False, passes + 1
        for pos in range(len(design)):
            rest = design[:pos] + design[pos + 1 :]
            stacked = blocks[rest].reshape(-1, params)
            chol = np.linalg.cholesky(stacked.T @ stacked)
            white = np.linalg.solve(chol, blocks.reshape(-1, params).T).T.reshape(size, WRENCH_ROWS, params)
            forms = white @ white.transpose(0, 2, 1) + np.eye(WRENCH_ROWS)
            gains = np.linalg.slogdet(forms)[1]
            gains[rest] = -np.inf
            best = int(np.argmax(gains))
            if best != design[pos] and gains[best] > gains[design[pos]] + tol:
                design[pos], improved = best, True
    return np.sort(np.array(design)), passes


def naive_iteration_seconds(blocks: np.ndarray, design: np.ndarray, sample: int) -> float:
    """One k = 1 DETMAX iteration with an SVD of the stacked Jacobian per trial design.

    The add step needs ``N - n`` SVDs of ``(n + 1) r x m`` matrices, the remove
    step ``n + 1``; ``sample`` + ``n + 1`` of them are timed one by one, and the
    median time is multiplied by the number of SVDs of the iteration.
    """
    size, _, params = blocks.shape
    outside = np.setdiff1d(np.arange(size), design)[:sample]
    stacked = blocks[design].reshape(-1, params)
    values, seconds = [], []
    for i in outside:  # each SVD timed alone: the median ignores bursts of other work
        start = time.perf_counter()
        values.append(indices_of_jacobian(np.vstack([stacked, blocks[i]]), design.shape[0] + 1).O1)
        seconds.append(time.perf_counter() - start)
    larger = np.append(design, outside[int(np.argmax(values))])
    for pos in range(larger.shape[0]):
        start = time.perf_counter()
        indices_of_jacobian(blocks[np.delete(larger, pos)].reshape(-1, params), design.shape[0])
        seconds.append(time.perf_counter() - start)
    return float(np.median(seconds)) * (size - design.shape[0] + larger.shape[0])


def load_baseline(revision: str) -> ModuleType | None:
    """``wrenchcal/design.py`` of a git revision of this repository, as a module (None if git cannot give it)."""
    root = Path(__file__).resolve().parent.parent
    try:
        source = subprocess.run(
            ["git", "show", f"{revision}:src/wrenchcal/design.py"], cwd=root, check=True, capture_output=True, text=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "design_baseline.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("design_baseline", path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    sys.modules["design_baseline"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def pipeline_child(size: int, n: int, seed: int) -> None:
    """One real pool of ``size`` MedRUE configurations: each stage's time and the peak RSS after it."""
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools

    def peak() -> float:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    robot = get_robot("medrue")
    start = time.perf_counter()
    whole, _ = make_pools(robot, size, np.random.default_rng(seed))
    stages = [("pool generation (workspace)", time.perf_counter() - start, peak())]
    start = time.perf_counter()
    ident, blocks = analyse_pool(robot, whole)
    stages.append((f"Jacobian + identifiability ({blocks.blocks.dtype}, m = {ident.rank})", time.perf_counter() - start, peak()))
    start = time.perf_counter()
    result = select_configurations(blocks.blocks, n, "O1")
    stages.append((f"O1 DETMAX n = {n} ({result.iterations} iterations)", time.perf_counter() - start, peak()))
    print(f"{'stage':50s} {'time/s':>8s} {'peak RSS/MB':>12s}")
    for label, seconds, rss in stages:
        print(f"{label:50s} {seconds:8.2f} {rss:12.0f}")
    print(f"{'total':50s} {sum(s for _, s, _ in stages):8.2f} {peak():12.0f}")


def current_rss_mb() -> float:
    """Resident memory of this process now (MB), from /proc/self/statm."""
    with open("/proc/self/statm") as statm:
        pages = int(statm.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"


def section(title: str) -> None:
    print(f"\n== {title}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-pool", type=int, default=40_000, help="candidates N (default 40000)")
    parser.add_argument("--n", type=int, default=100, help="configurations to choose (default 100)")
    parser.add_argument("--m", type=int, default=29, help="identifiable parameters (default 29)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic pool (default 0)")
    parser.add_argument("--scale-to", type=int, default=1_000_000, help="largest pool of the scaling run")
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing, the fastest is shown (default 3)")
    parser.add_argument("--quick", action="store_true", help="small pools, for a smoke test")
    parser.add_argument("--baseline", default=BASELINE, help="git revision of the design.py to compare with ('' for none)")
    parser.add_argument("--baseline-max", type=int, default=200_000, help="largest pool the baseline is also timed on")
    parser.add_argument("--pipeline", type=int, default=0, help="also measure a real MedRUE pool of this size (0: skip)")
    parser.add_argument("--pipeline-child", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pipeline_child:
        pipeline_child(args.pipeline_child, args.n, args.seed)
        return
    n_pool, scale_to, naive_sample = args.n_pool, args.scale_to, 300
    if args.quick:
        n_pool, scale_to, naive_sample = min(n_pool, 4_000), min(scale_to, 20_000), 50

    print("wrenchcal DETMAX benchmark")
    print(f"cores: os.cpu_count() = {os.cpu_count()}, usable = {len(os.sched_getaffinity(0))}; numpy {np.__version__}")
    print(f"pool N = {n_pool}, n = {args.n}, m = {args.m}, r = {WRENCH_ROWS}, seed = {args.seed}; {load()}")
    blocks = make_blocks(n_pool, args.m, np.random.default_rng(args.seed))

    section(f"O1 (D-optimal): DETMAX and baselines (fastest of {args.repeat} runs; Fedorov: 1 run)")
    repeat = args.repeat
    start_only = timed(
        lambda: select_configurations(blocks, args.n, "O1", settings=DetmaxSettings(max_iterations=0)), repeat
    )
    exchange = timed(
        lambda: select_configurations(blocks, args.n, "O1", settings=DetmaxSettings(max_excursion=1)), repeat
    )
    detmax = timed(lambda: select_configurations(blocks, args.n, "O1"), repeat)
    fedorov_start = time.perf_counter()
    fedorov, passes = fedorov_exchange(blocks, start_only.result.indices)
    fedorov_seconds = time.perf_counter() - fedorov_start
    default = DetmaxSettings()
    print(f"{'method':44s} {'time/s':>8s} {'log det M':>12s} {'O1':>10s}")
    rows = [
        ("greedy start only", start_only.seconds, start_only.result.indices),
        ("greedy + exchange (DETMAX, max_excursion=1)", exchange.seconds, exchange.result.indices),
        ("greedy + Fedorov exchange (plain numpy)", fedorov_seconds, fedorov),
        (f"DETMAX (max_excursion={default.max_excursion}, default)", detmax.seconds, detmax.result.indices),
    ]
    for label, seconds, rows_chosen in rows:
        o1 = indices_of_jacobian(blocks[rows_chosen].reshape(-1, args.m), args.n).O1
        print(f"{label:44s} {seconds:8.2f} {logdet(blocks, rows_chosen):12.4f} {o1:10.6f}")
    print(
        f"DETMAX: {detmax.result.iterations} iterations ({int(detmax.result.accepted.sum())} accepted), "
        f"stop: {detmax.result.stop_reason}; Fedorov: {passes} passes"
    )
    gap = logdet(blocks, detmax.result.indices) - max(logdet(blocks, exchange.result.indices), logdet(blocks, fedorov))
    print(f"log det of DETMAX minus the better baseline: {gap:+.4f}")

    baseline = load_baseline(args.baseline) if args.baseline else None
    if baseline is None:
        print(f"\n(no baseline: git show {args.baseline or '-'}:src/wrenchcal/design.py failed or was not asked for)")
    else:
        section(f"O1 old vs new, same pool, same run (old: design.py at {args.baseline[:12]}; fastest of {repeat})")
        print(f"{'run':28s} {'old/s':>8s} {'new/s':>8s} {'old/new':>8s} {'exact old':>10s} {'exact new':>10s}  same design")
        for label, settings in (("greedy start only", {"max_iterations": 0}), ("DETMAX (default)", {})):
            old = timed(lambda settings=settings: baseline.select_configurations(blocks, args.n, "O1", settings=baseline.DetmaxSettings(**settings)), repeat)
            new = timed(lambda settings=settings: select_configurations(blocks, args.n, "O1", settings=DetmaxSettings(**settings)), repeat)
            same = old.result.indices.tolist() == new.result.indices.tolist()
            print(
                f"{label:28s} {old.seconds:8.2f} {new.seconds:8.2f} {old.seconds / new.seconds:8.2f} "
                f"{old.result.exact_evaluations:10d} {new.result.exact_evaluations:10d}  {same}"
            )
        print("exact: candidate gains computed exactly (old: all Woodbury-updated Q_i kept; new: bound-screened)")

    section("naive SVD-per-candidate DETMAX, one iteration (k = 1: one add, one remove)")
    naive = naive_iteration_seconds(blocks, start_only.result.indices, naive_sample)
    per_iteration = (exchange.seconds - start_only.seconds) / max(exchange.result.iterations, 1)
    print(f"naive: {naive:.2f} s per iteration (median of {naive_sample + args.n + 1} single SVDs x {n_pool + 1} SVDs)")
    print(f"wrenchcal (greedy+exchange run minus the start, per iteration): {per_iteration * 1e3:.1f} ms")
    print(f"speed ratio: {naive / per_iteration:.0f}x")

    section(f"O2-O5: DETMAX with eigenvalue-bound screening (fastest of {args.repeat} runs)")
    start_evaluations = start_only.result.exact_evaluations  # the greedy start, shared by every index
    print(f"{'index':6s} {'time/s':>8s} {'start':>10s} {'final':>10s} {'iter':>5s} {'eigvalsh':>9s} {'of unscreened':>16s}")
    for index in INDEX_NAMES[1:]:
        run = timed(lambda index=index: select_configurations(blocks, args.n, index), repeat)
        res = run.result
        solved = res.exact_evaluations - start_evaluations
        brute_force = int(np.abs(res.excursion_lengths).sum()) * (n_pool + args.n)
        print(
            f"{index:6s} {run.seconds:8.2f} {res.start_value:10.5g} {res.value:10.5g} "
            f"{res.iterations:5d} {solved:9d} {solved / brute_force:16.2%}"
        )
    print("eigvalsh: m x m eigenvalue problems solved by DETMAX (start excluded); last column: their share")
    print("of the ~(N + n) per add/remove pair that the same search without screening would solve")
    print(load())

    section("O1 scaling with the pool size (1 run each)")
    print(f"{'N':>9s} {'dtype':>8s} {'time/s':>8s} {'old/s':>8s} {'iter':>5s} {'blocks/MB':>10s} {'peak extra/MB':>14s} {'peak RSS/MB':>12s}")
    size = n_pool
    sizes = []
    while size < scale_to:
        sizes.append(size)
        size *= 5
    sizes.append(scale_to)
    for size in sizes:
        for dtype in (np.float64, np.float32):
            pool = make_blocks(size, args.m, np.random.default_rng(args.seed)).astype(dtype, copy=False)
            before = current_rss_mb()
            run = timed(lambda pool=pool: select_configurations(pool, args.n, "O1"))
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            old_seconds = "-"
            if baseline is not None and dtype == np.float64 and size <= args.baseline_max:
                old = timed(lambda pool=pool: baseline.select_configurations(pool, args.n, "O1"))
                old_seconds = f"{old.seconds:.2f}"
            print(
                f"{size:9d} {np.dtype(dtype).name:>8s} {run.seconds:8.2f} {old_seconds:>8s} {run.result.iterations:5d} "
                f"{pool.nbytes / 2**20:10.0f} {peak - before:14.0f} {peak:12.0f}"
            )
            del pool
    print("peak extra: peak resident memory of the process during the run minus the resident memory before it")
    print("(peak RSS is the process's maximum so far: an earlier, larger stage can set it)")
    print(load())

    if args.pipeline:
        section(f"real pool: {args.pipeline} MedRUE configurations, fresh process (pool + Jacobian + O1 selection)")
        command = [sys.executable, __file__, "--pipeline-child", str(args.pipeline), "--n", str(args.n), "--seed", str(args.seed)]
        print(subprocess.run(command, check=True, capture_output=True, text=True).stdout, end="")
        print(load())


if __name__ == "__main__":
    main()

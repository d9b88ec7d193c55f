"""O1 DETMAX from scratch on a real robot pool (issue 12's "O1 100 of 40,000 <= 1 s"): old vs new, paired.

Builds the robot's default pool Ω (40,000 configurations for the MedRUE) and its
scaled blocks once, then times ``select_configurations(blocks, n)`` with no cached
greedy start: the greedy start and the DETMAX excursions, as ``select --no-cache``
runs them.  The ``design.py`` of ``--baseline REV`` (loaded from git, as
``bench_design.py`` does) and this checkout's are run alternately, ``--repeats``
times each, so that a pair sees the same machine load; it prints the best and the
median of each, the median of the paired ratios (new / old), the stages of the new
code (greedy start, excursions) and whether both chose the same design.

    python benchmarks/bench_o1_from_scratch.py [--robot medrue] [--n 100] [--repeats 7] [--baseline REV]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the wrenchcal command runs

import numpy as np  # noqa: E402

from bench_design import load_baseline  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="medrue")
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--baseline", default="3758d47", help="git revision of the old design.py (default: session 8's last commit)")
    options = parser.parse_args()

    from wrenchcal import design
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools, pool_generator

    old = load_baseline(options.baseline)
    if old is None:
        raise SystemExit(f"git show {options.baseline}:src/wrenchcal/design.py failed")
    robot = get_robot(options.robot)
    whole, _ = make_pools(robot, None, pool_generator(0))
    blocks = analyse_pool(robot, whole)[1].blocks
    print(f"cores: {os.cpu_count()}  load average: {os.getloadavg()[0]:.2f}  robot: {robot.name}  pool {blocks.shape}  n = {options.n}")

    times: dict[str, list[float]] = {"old": [], "new": []}
    designs: dict[str, tuple[tuple[int, ...], float]] = {}
    for _ in range(options.repeats):
        for name, module in (("old", old), ("new", design)):
            start = time.perf_counter()
            result = module.select_configurations(blocks, options.n)
            times[name].append(time.perf_counter() - start)
            designs[name] = (tuple(result.indices.tolist()), result.value)
    for name, values in times.items():
        print(f"{name} ({options.baseline if name == 'old' else 'this checkout'}): best {min(values):.3f} s, median {np.median(values):.3f} s, O1 = {designs[name][1]!r}")
    ratios = np.array(times["new"]) / np.array(times["old"])
    print(f"paired ratio new/old: median {np.median(ratios):.3f} (range {ratios.min():.3f}-{ratios.max():.3f}); same design: {designs['old'][0] == designs['new'][0]}")

    settings = design.DetmaxSettings()
    start = time.perf_counter()
    rows = design.informative_rows(blocks, settings.chunk_size)
    reduced = time.perf_counter()
    order, _, _ = design._greedy_start(design._Pool(rows, settings.chunk_size), options.n, settings)
    middle = time.perf_counter()
    result = design.select_configurations(blocks, options.n, start_indices=order)
    end = time.perf_counter()
    print(
        f"new, by stage: informative rows {reduced - start:.3f} s ({blocks.shape[1]} -> {rows.shape[1]} per block), "
        f"greedy start {middle - reduced:.3f} s, excursions from it {end - middle:.3f} s, rows included ({result.iterations} iterations)"
    )


if __name__ == "__main__":
    main()

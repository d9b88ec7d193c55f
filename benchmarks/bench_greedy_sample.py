"""The greedy start's ridge phase on a sample (large pools): final O1 and DETMAX time against a whole-pool start.

For each robot, pool size and pool seed, builds the pool Ω as ``wrenchcal select
--no-cache --pool-size N`` builds it (:func:`wrenchcal.workspace.make_pools` from
:func:`~wrenchcal.workspace.pool_generator`, :func:`wrenchcal.jacobian.analyse_pool`),
then runs O1 DETMAX (:func:`wrenchcal.design.select_configurations`) twice in the
same process: with the greedy start over the whole pool (``GREEDY_SAMPLE_FROM``
raised above N) and with the default, which takes the start's ridge-dominated
first steps over a sample on a pool of more than ``GREEDY_SAMPLE_FROM``
candidates.  Prints each run's wall time, start and final O1, and the relative
change of the final O1 (docs/design_selection.md, "Issue 12, session 10").

    python benchmarks/bench_greedy_sample.py [--robots medrue,ur5e] [--sizes 1000000] [--seeds 0] [--n 100]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the wrenchcal command runs

import numpy as np  # noqa: E402

from wrenchcal import design  # noqa: E402
from wrenchcal.jacobian import analyse_pool  # noqa: E402
from wrenchcal.robots import get_robot  # noqa: E402
from wrenchcal.workspace import make_pools, pool_generator  # noqa: E402


def timed_selection(blocks: np.ndarray, n: int, sample_from: int) -> tuple[float, float, float]:
    """Wall seconds, start O1 and final O1 of ``select_configurations(blocks, n)`` with ``GREEDY_SAMPLE_FROM = sample_from``."""
    default = design.GREEDY_SAMPLE_FROM
    design.GREEDY_SAMPLE_FROM = sample_from
    try:
        start = time.perf_counter()
        result = design.select_configurations(blocks, n, "O1")
        return time.perf_counter() - start, result.start_value, result.value
    finally:
        design.GREEDY_SAMPLE_FROM = default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="medrue,ur5e")
    parser.add_argument("--sizes", default="1000000", help="comma-separated pool sizes")
    parser.add_argument("--seeds", default="0", help="comma-separated pool seeds")
    parser.add_argument("--n", type=int, default=100)
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}; n = {args.n}; sample above {design.GREEDY_SAMPLE_FROM} candidates")
    print(f"{'robot':8s} {'N':>8s} {'seed':>4s}  {'whole-pool start: s, start O1, O1':38s}  {'sample start: s, start O1, O1':38s}  relative O1")
    for name in args.robots.split(","):
        robot = get_robot(name)
        for size in (int(s) for s in args.sizes.split(",")):
            for seed in (int(s) for s in args.seeds.split(",")):
                whole, _ = make_pools(robot, size, pool_generator(seed))
                blocks = analyse_pool(robot, whole)[1].blocks
                plain = timed_selection(blocks, args.n, size + 1)
                sampled = timed_selection(blocks, args.n, design.GREEDY_SAMPLE_FROM)
                cells = ["{:6.2f} {:.9f} {:.9f}".format(*run) for run in (plain, sampled)]
                print(f"{name:8s} {size:8d} {seed:4d}  {cells[0]:38s}  {cells[1]:38s}  {sampled[2] / plain[2] - 1.0:+.2e}", flush=True)


if __name__ == "__main__":
    main()

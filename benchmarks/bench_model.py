"""Speed of the MedRUE forward model and its Jacobians.

Targets (issue: foundation): forward model on 40,000 configurations <= 50 ms;
both Jacobians (wrench and position) on 40,000 configurations <= 1 s, on a
2-core machine. Prints the median and best of several repeats.

    python benchmarks/bench_model.py [--n 40000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wrenchcal.robots.medrue import MedRUE
from wrenchcal.workspace import whole_workspace_pool


def timed(function, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40000, help="configurations")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    robot = MedRUE()
    config = dict(robot.config["pools"]["whole"], configurations=args.n)
    q = whole_workspace_pool(robot, config, np.random.default_rng(0)).q
    print(f"cores: {os.cpu_count()}  configurations: {len(q)}")
    for name, function, target in (
        ("forward", lambda: robot.forward(q), 0.050),
        ("jacobians (wrench + position)", lambda: robot.jacobians(q), 1.0),
    ):
        times = timed(function, args.repeats)
        median = float(np.median(times))
        print(f"{name:32s} median {median * 1e3:8.1f} ms  best {min(times) * 1e3:8.1f} ms  target {target * 1e3:6.0f} ms  {'OK' if median <= target else 'OVER'}")


if __name__ == "__main__":
    main()

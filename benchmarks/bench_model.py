"""Speed of the forward models and their exact Jacobians, for every robot.

Targets: MedRUE forward on 40,000 configurations <= 50 ms and both Jacobians
<= 1 s (issue: foundation); forward + both Jacobians of a 7-joint arm (the
Panda) on 40,000 configurations <= 0.5 s (issue: serial arms), on a 2-core
machine. The baseline measured in the same run is the same Jacobians by central
finite differences (2 P forward evaluations), what a model without exact
derivatives would cost. Prints the median and best of several repeats.

    python benchmarks/bench_model.py [--robots medrue,ur5e,panda] [--n 40000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wrenchcal.robots import get_robot


def timed(function, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def finite_differences(robot, q: np.ndarray) -> None:
    """Both Jacobians by central differences: the baseline."""
    p = robot.params.nominal
    for k in range(len(p)):
        step = np.zeros_like(p)
        step[k] = 1e-6
        robot.forward(q, p + step)
        robot.forward(q, p - step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="medrue,ur5e,panda", help="comma-separated robot names or files")
    parser.add_argument("--n", type=int, default=40000, help="configurations")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}  configurations: {args.n}  load average: {os.getloadavg()[0]:.2f}")
    for name in args.robots.split(","):
        robot = get_robot(name)
        q = robot.workspace.pools(robot, args.n, np.random.default_rng(0))[0].q  # type: ignore[attr-defined]
        rows = [
            ("forward", lambda: robot.forward(q), 0.050 if name == "medrue" else None),
            ("jacobians (wrench + position)", lambda: robot.jacobians(q), 1.0 if name == "medrue" else 0.5),
        ]
        print(f"{name}: {len(robot.joints)} joints, {len(robot.params)} parameters")
        medians = {}
        for label, function, target in rows:
            times = timed(function, args.repeats)
            medians[label] = float(np.median(times))
            verdict = "" if target is None else f"  target {target * 1e3:6.0f} ms  {'OK' if medians[label] <= target else 'OVER'}"
            print(f"    {label:32s} median {medians[label] * 1e3:8.1f} ms  best {min(times) * 1e3:8.1f} ms{verdict}")
        baseline = float(np.median(timed(lambda: finite_differences(robot, q), 1)))
        print(f"    {'baseline: central differences':32s}        {baseline * 1e3:8.1f} ms  (exact Jacobians {baseline / medians['jacobians (wrench + position)']:.1f}x faster)")


if __name__ == "__main__":
    main()

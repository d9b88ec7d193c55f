"""O1 DETMAX from scratch on a pool's 6-row blocks and on their 5 informative rows (an idea measured, not kept).

A gravity wrench has ``F · T = 0`` (the torque of a force about a point is
perpendicular to it), so every block ``J_i`` (6 x m) of the gravity-wrench
Jacobian has the left null vector ``[T; F]``: one Householder reflection per
block moves it onto the last row, which is then zero to rounding and can be
dropped. ``J_i^T J_i`` and the O1 gains are unchanged, so DETMAX chooses the same
design, with a sixth less arithmetic and a tighter Hadamard bound. This script
times ``select_configurations(blocks, n)`` (no cached greedy start) on both, in
one process, alternating, and prints the cost of the reduction itself (the
pool's wrench at nominal parameters and the reflections) and whether the designs
are the same (docs/design_selection.md, "Issue 12, session 8").

    python benchmarks/bench_informative_rows.py [--robot medrue] [--n 100] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the wrenchcal command runs


def informative_rows(blocks: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """The 5 rows of each block after the Householder reflection that maps ``[T; F]`` onto the last row, ``(N, 5, m)``."""
    null = np.concatenate([wrench[:, 3:], wrench[:, :3]], axis=1)
    null /= np.linalg.norm(null, axis=1, keepdims=True)
    v = null.copy()
    v[:, 5] += np.where(null[:, 5] >= 0.0, 1.0, -1.0)  # H = I - 2 v v^T / v^T v maps the null vector to -+e_6
    projection = np.einsum("na,nak->nk", v, blocks)
    reflected = blocks - (2.0 / np.einsum("na,na->n", v, v))[:, None, None] * v[:, :, None] * projection[:, None, :]
    dropped = np.abs(reflected[:, 5]).max() / np.abs(blocks).max()
    print(f"dropped row, largest entry relative to the blocks' largest: {dropped:.1e}")
    return np.ascontiguousarray(reflected[:, :5])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="medrue")
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args()

    from wrenchcal.design import select_configurations
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot(options.robot)
    whole, _ = make_pools(robot, None, pool_generator(0))
    blocks = analyse_pool(robot, whole)[1].blocks
    start = time.perf_counter()
    wrench = robot.forward(whole.q).wrench
    middle = time.perf_counter()
    reduced = informative_rows(blocks, wrench)
    end = time.perf_counter()
    print(f"cores: {os.cpu_count()}  load average: {os.getloadavg()[0]:.2f}  robot: {robot.name}  pool {blocks.shape}  n = {options.n}")
    print(f"reduction: wrench {middle - start:.3f} s, reflections {end - middle:.3f} s")
    times: dict[str, list[float]] = {"6 rows": [], "5 rows": []}
    designs = {}
    for _ in range(options.repeats):
        for name, b in (("6 rows", blocks), ("5 rows", reduced)):
            t = time.perf_counter()
            result = select_configurations(b, options.n)
            times[name].append(time.perf_counter() - t)
            designs[name] = (tuple(result.indices), result.value)
    for name, values in times.items():
        print(f"O1 DETMAX from scratch, {name}: best {min(values):.3f} s, median {float(np.median(values)):.3f} s, O1 = {designs[name][1]!r}")
    print(f"ratio of medians: {np.median(times['6 rows']) / np.median(times['5 rows']):.2f}x; same design: {designs['6 rows'][0] == designs['5 rows'][0]}")


if __name__ == "__main__":
    main()

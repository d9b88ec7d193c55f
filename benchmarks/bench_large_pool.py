"""Large pools (issue 12): wall time, CPU time and peak memory of `select`'s pipeline, old vs new.

For each robot and pool size, one fresh process per code version runs what
``wrenchcal select --no-cache --pool-size N --n 100`` runs: the pool Ω
(:func:`wrenchcal.workspace.make_pools` from :func:`~wrenchcal.workspace.pool_generator`),
its Jacobian, identifiability and scaled blocks (:func:`wrenchcal.jacobian.analyse_pool`:
a pool of more than 200,000 chunk by chunk, float32 blocks) and O1 DETMAX
(:func:`wrenchcal.design.select_configurations`, seeded as the command seeds it).  It prints
the CPU seconds of each stage, the whole process's CPU and wall time and its peak resident
memory (``wait4``), and whether the versions agree: the same pool (bytes), the same
identifiable set and elimination order, singular values (largest relative difference),
the same blocks (bytes) and the same chosen configurations.

* new: a copy of this checkout's ``src/`` taken at the start (edits made meanwhile do not
  count), or with ``--new REV`` the ``src/`` of git revision REV (``git archive``);
* old, ``--baseline REV``: the ``src/`` of git revision REV, in the same run.

Every process runs with one BLAS thread, as the ``wrenchcal`` command does.  Wall
times depend on what else runs on the machine; the load average is printed before
each run, and CPU times are the steadier figure.

    python benchmarks/bench_large_pool.py [--sizes 100000,1000000] [--robots medrue,ur5e]
                                          [--n 100] [--seed 0] [--baseline REV] [--new REV]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

#: The child: argv robot, size, n, seed, output .npz; prints one JSON line of stage CPU times.
CHILD = """
import json, sys, time
import numpy as np
from wrenchcal.design import select_configurations
from wrenchcal.jacobian import analyse_pool
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools, pool_generator

name, size, n, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
robot = get_robot(name)
stages = {}
start = time.process_time()
whole, _ = make_pools(robot, size, pool_generator(seed))
stages["pool"] = time.process_time() - start
start = time.process_time()
ident, blocks = analyse_pool(robot, whole)
stages["analysis"] = time.process_time() - start
start = time.process_time()
result = select_configurations(blocks.blocks, n, index="O1", rng=np.random.default_rng(seed))
stages["detmax"] = time.process_time() - start
np.savez(out, q=whole.q, blocks=blocks.blocks, chosen=np.asarray(result.indices), value=result.value,
         identifiable=np.array(ident.identifiable_names), eliminated=np.array([e.name for e in ident.eliminated]),
         singular_values=ident.singular_values)
print(json.dumps(stages | {"m": ident.rank, "dtype": str(blocks.blocks.dtype), "iterations": result.iterations}))
"""


def snapshot(label: str, revision: str | None, folder: Path) -> Path:
    """The ``src/`` of this checkout (``revision`` None) or of a git revision, copied under ``folder``."""
    target = folder / label
    if revision is None:
        shutil.copytree(REPO / "src", target / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    else:
        target.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", revision, "src"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target / "src"


def run_child(src: Path, robot: str, size: int, n: int, seed: int, out: Path) -> dict:
    """One fresh process: its JSON line plus ``cpu_s`` (user + system), ``wall_s`` and ``peak_mb`` from ``wait4``."""
    env = os.environ | {"PYTHONPATH": str(src), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", CHILD, robot, str(size), str(n), str(seed), str(out)], env=env, stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"{robot} {size}: the child failed (exit {process.returncode})")
    stages = json.loads(output.strip().splitlines()[-1])
    return stages | {"cpu_s": usage.ru_utime + usage.ru_stime, "wall_s": wall, "peak_mb": usage.ru_maxrss / 1024}


def compare(old: Path, new: Path) -> str:
    """How the two versions' outputs agree, in one line."""
    a, b = np.load(old), np.load(new)
    parts = [
        "pool " + ("identical" if np.array_equal(a["q"], b["q"]) else "DIFFERENT"),
        "identifiable set and eliminations " + ("identical" if np.array_equal(a["identifiable"], b["identifiable"]) and np.array_equal(a["eliminated"], b["eliminated"]) else "DIFFERENT"),
    ]
    if a["singular_values"].shape == b["singular_values"].shape:
        relative = np.max(np.abs(a["singular_values"] - b["singular_values"]) / a["singular_values"])
        parts.append(f"singular values within {relative:.1e} (relative)")
    parts.append("blocks " + ("identical" if a["blocks"].dtype == b["blocks"].dtype and np.array_equal(a["blocks"], b["blocks"]) else "DIFFERENT"))
    parts.append("chosen configurations " + ("identical" if np.array_equal(a["chosen"], b["chosen"]) else "DIFFERENT") + f" (O1 {float(a['value']):.9g} vs {float(b['value']):.9g})")
    return "; ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,1000000", help="pool sizes, comma-separated (default 100000,1000000)")
    parser.add_argument("--robots", default="medrue,ur5e", help="robots, comma-separated (default medrue,ur5e)")
    parser.add_argument("--n", type=int, default=100, help="configurations to choose (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="--seed of select (default 0)")
    parser.add_argument("--baseline", default=None, help="git revision to compare with, in the same run (default: none)")
    parser.add_argument("--new", default=None, help="git revision to measure as new (default: this checkout's src/)")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    robots = args.robots.split(",")
    with tempfile.TemporaryDirectory(prefix="bench_large_pool_") as tmp:
        folder = Path(tmp)
        versions = [("new" if args.new is None else f"new ({args.new})", snapshot("new", args.new, folder))]
        if args.baseline:
            versions.insert(0, (f"old ({args.baseline})", snapshot("old", args.baseline, folder)))
        print(f"{os.cpu_count()} cores; one BLAS thread per process; n = {args.n}, seed {args.seed}")
        print(f"{'robot':8s} {'N':>8s} {'version':24s} {'pool':>7s} {'analysis':>9s} {'DETMAX':>7s} {'CPU/s':>7s} {'wall/s':>7s} {'peak RSS/MB':>12s}  load (1 min)")
        for robot in robots:
            for size in sizes:
                results = []
                for label, src in versions:
                    out = folder / f"{label.split()[0]}-{robot}-{size}.npz"
                    load = os.getloadavg()[0]
                    r = run_child(src, robot, size, args.n, args.seed, out)
                    results.append((r, out))
                    print(
                        f"{robot:8s} {size:8d} {label:24s} {r['pool']:7.2f} {r['analysis']:9.2f} {r['detmax']:7.2f} {r['cpu_s']:7.2f} {r['wall_s']:7.2f} {r['peak_mb']:12.0f}  {load:.2f}",
                        flush=True,
                    )
                if len(results) == 2:
                    (old, old_out), (new, new_out) = results
                    ratios = ", ".join(f"{key} {old[key] / new[key]:.2f}x" for key in ("pool", "analysis", "detmax", "cpu_s", "wall_s") if new[key] > 0)
                    print(f"{'':8s} {'':8s} old/new: {ratios}; peak RSS {old['peak_mb'] / new['peak_mb']:.2f}x")
                    print(f"{'':8s} {'':8s} {compare(old_out, new_out)}", flush=True)


if __name__ == "__main__":
    main()

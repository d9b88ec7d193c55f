"""FIGAROH 1.0.2's ``Detmax`` against wrenchcal's DETMAX on the same MedRUE pools.

For each pool size (default 2,000 and 5,000 configurations of Ω, seed 0), the
column-scaled blocks of the identifiable parameters are computed once
(:func:`wrenchcal.jacobian.analyse_pool`, what ``wrenchcal select`` uses), then:

* wrenchcal: :func:`wrenchcal.design.select_configurations`, O1, greedy start
  (what ``wrenchcal select --index O1`` runs);
* FIGAROH: ``figaroh.optimal.base_optimal_calibration.Detmax(pool, n).main_algo()``
  with ``pool = {i: J_i^T J_i}`` (its candidate format), from its random start
  (Python's ``random`` seeded with ``--seed``), stopped after ``--figaroh-limit``
  seconds if it has not converged by then.

Both designs are scored by the same function: ``log det M`` and O1 of the
stacked blocks.  FIGAROH is not a dependency of wrenchcal: if it does not import
in this interpreter, give one where it does (``--figaroh-python``, e.g. a venv
with ``pip install figaroh``, which brings pinocchio); otherwise the benchmark
says so and times wrenchcal alone.

    python benchmarks/bench_figaroh.py [--sizes 2000 5000] [--n 100] [--seed 0]
                                       [--figaroh-python /tmp/fig/bin/python]
                                       [--figaroh-limit 600]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def figaroh_child(blocks_path: str, n: int, seed: int, limit: float) -> None:
    """Run FIGAROH's Detmax on the blocks in ``blocks_path``; print one JSON line."""
    import random

    from figaroh.optimal.base_optimal_calibration import Detmax

    blocks = np.load(blocks_path)
    pool = {i: blocks[i].T @ blocks[i] for i in range(blocks.shape[0])}

    class TimedOut(Exception):
        pass

    class Limited(Detmax):
        def get_critD(self, chosen):  # noqa: N802 (FIGAROH's name)
            if time.perf_counter() - started > limit:
                raise TimedOut
            return super().get_critD(chosen)

    random.seed(seed)
    optimizer = Limited(pool, n)
    started = time.perf_counter()
    finished = True
    try:
        optimizer.main_algo()
    except TimedOut:
        finished = False
    seconds = time.perf_counter() - started
    # main_algo keeps its design in a local variable and returns only its criterion history
    # (picos DetRootN = det(M)^(1/m)): the last value scores its design.
    history = [float(v) for v in optimizer.opt_critD]
    print(json.dumps({"seconds": seconds, "iterations": len(history), "finished": finished, "det_root": history[-1] if history else None}))


def figaroh_runs_here() -> bool:
    try:
        import figaroh.optimal.base_optimal_calibration  # noqa: F401
    except Exception:  # any import failure (missing pinocchio, picos, ...) means: not here
        return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2000, 5000], help="pool sizes (default 2000 5000)")
    parser.add_argument("--n", type=int, default=100, help="configurations to choose (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pools and of FIGAROH's random start")
    parser.add_argument("--figaroh-python", default=None, help="a Python interpreter in which figaroh imports")
    parser.add_argument("--figaroh-limit", type=float, default=600.0, help="seconds after which FIGAROH is stopped")
    parser.add_argument("--figaroh-child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.figaroh_child:
        path, n, seed, limit = args.figaroh_child
        figaroh_child(path, int(n), int(seed), float(limit))
        return

    from wrenchcal.design import select_configurations
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools

    here = figaroh_runs_here()
    python = sys.executable if here else args.figaroh_python
    print("FIGAROH Detmax vs wrenchcal DETMAX (O1), MedRUE pools")
    print(f"cores: {len(os.sched_getaffinity(0))} usable; load average {os.getloadavg()[0]:.2f}")
    if python is None:
        print("figaroh does not import in this interpreter and no --figaroh-python was given: wrenchcal is timed alone")
        print("(pip install figaroh in a virtual environment, which brings pinocchio, then pass its python)")
    else:
        print(f"figaroh runs in: {python}")
    robot = get_robot("medrue")
    print(f"{'pool':>6s} {'method':10s} {'time/s':>9s} {'iter':>6s} {'log det M':>11s} {'O1':>9s}  note")
    for size in args.sizes:
        whole, _ = make_pools(robot, size, np.random.default_rng(args.seed))
        ident, scaled = analyse_pool(robot, whole)
        blocks = scaled.blocks
        m = blocks.shape[2]
        start = time.perf_counter()
        ours = select_configurations(blocks, args.n, "O1")
        seconds = time.perf_counter() - start
        stacked = blocks[ours.indices].reshape(-1, m)
        logdet = float(np.linalg.slogdet(stacked.T @ stacked)[1])
        print(f"{size:6d} {'wrenchcal':10s} {seconds:9.2f} {ours.iterations:6d} {logdet:11.4f} {ours.value:9.5f}  m = {m}")
        if python is None:
            continue
        with tempfile.TemporaryDirectory() as folder:
            path = str(Path(folder) / "blocks.npy")
            np.save(path, blocks)
            command = [python, __file__, "--figaroh-child", path, str(args.n), str(args.seed), str(args.figaroh_limit)]
            done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            print(f"{size:6d} {'FIGAROH':10s} failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else done.returncode}")
            continue
        result = json.loads(done.stdout.strip().splitlines()[-1])
        det_root = result["det_root"]
        if det_root is None:
            print(f"{size:6d} {'FIGAROH':10s} {result['seconds']:9.2f} {0:6d} {'-':>11s} {'-':>9s}  stopped before its first iteration")
            continue
        their_logdet = m * float(np.log(det_root))
        their_o1 = float(np.exp(their_logdet / (2 * m)) / np.sqrt(args.n))
        note = "converged" if result["finished"] else f"stopped at the {args.figaroh_limit:.0f} s limit"
        print(f"{size:6d} {'FIGAROH':10s} {result['seconds']:9.2f} {result['iterations']:6d} {their_logdet:11.4f} {their_o1:9.5f}  {note}")
    print("log det M and O1 = exp(log det M / 2m) / sqrt(n) of the same scaled blocks; FIGAROH's from its DetRootN history")


if __name__ == "__main__":
    main()

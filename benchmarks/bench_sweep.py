"""Wall time of `wrenchcal sweep` on 1 and 2 local workers and on a 2-worker Dask LocalCluster, and that the CSVs are identical.

Target (issue 12): a sweep over 4 n x 2 indices x 2 noise levels x K MedRUE robots
(K = 50 in the issue), timed with 1 and 2 workers and a 2-worker LocalCluster,
identical CSVs. Each run is the command itself (a fresh process: imports, pool,
plans and calibrations); the ratios are against the 1-worker run of the same
invocation of this script.

    python benchmarks/bench_sweep.py [--monte-carlo K] [--pool-size N] [--samples S] [--no-dask]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(label: str, grid: list[str], extra: list[str], folder: Path) -> tuple[float, bytes]:
    out = folder / label.replace(" ", "_")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from wrenchcal.console import main; main()", *grid, *extra, "--out", str(out)], check=True, stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - start
    return seconds, (out / "sweep.csv").read_bytes()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--monte-carlo", type=int, default=50, help="robots K per cell (the issue: 50)")
    parser.add_argument("--pool-size", type=int, default=4000, help="configurations of the pool Ω")
    parser.add_argument("--samples", default="50", help="samples per configuration")
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    args = parser.parse_args()
    grid = [
        "sweep", "--robot", "medrue", "--n", "20,30,40,60", "--index", "O1,I", "--noise", "1.0,0.5", "--samples", args.samples,
        "--monte-carlo", str(args.monte_carlo), "--pool-size", str(args.pool_size), "--seed", "0",
    ]
    cells = 4 * 2 * 2
    print(f"cores: {os.cpu_count()}; {cells} cells x {args.monte_carlo} robots = {cells * args.monte_carlo} calibrations; pool {args.pool_size}, {args.samples} samples")
    runs = [("1 worker", ["--workers", "1"]), ("2 workers", ["--workers", "2"])]
    if not args.no_dask and importlib.util.find_spec("distributed") is not None:
        runs.append(("LocalCluster 2", ["--scheduler", "local", "--workers", "2"]))
    with tempfile.TemporaryDirectory() as folder:
        results = {label: run(label, grid, extra, Path(folder)) for label, extra in runs}
    base_s, base_csv = results["1 worker"]
    for label, (seconds, csv) in results.items():
        same = "identical CSV" if csv == base_csv else "CSV DIFFERS"
        print(f"{label:16s} {seconds:8.1f} s   speed-up x{base_s / seconds:.2f} against 1 worker   {same}")


if __name__ == "__main__":
    main()

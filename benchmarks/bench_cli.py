"""Whole-process wall times of the commands that build pools, with and without the pool cache.

Targets (issue 12, a quiet 2-core machine): with a warm cache `select --index O1
--n 100` <= 1.5 s, `plan --n 60` <= 2 s, `calibrate` (60 poses) <= 1 s; cold
<= 4 s; `import wrenchcal` <= 0.3 s. Every figure is the median of --repeats
runs of a fresh process (`python -c "from wrenchcal.cli import main; main()"`,
what the `wrenchcal` script runs), measured in this one run:

* no-cache: `--no-cache`, the behaviour before the cache (pools sampled, Jacobians computed);
* cold: the cache folder emptied before every run (sample, compute and write the entries);
* warm: after one run has filled the cache;
* --baseline REV: the same commands on the code of git revision REV (extracted
  with `git archive` to a temporary folder), no cache.

The code timed is a copy of this checkout's src/ taken at the start (PYTHONPATH),
so that edits made meanwhile neither change the figures nor the cache keys (which
cover the package's source); the cache folder is a temporary one
(WRENCHCAL_CACHE), never the user's.

    python benchmarks/bench_cli.py [--robot medrue] [--repeats 3] [--baseline REV] [--only select,plan]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLI = "import sys; from wrenchcal.cli import main; sys.exit(main())"
TARGETS_S = {"select": (1.5, 4.0), "plan": (2.0, 4.0), "calibrate": (1.0, 4.0)}  # (warm, cold)


def wall(args: list[str], env: dict[str, str], repeats: int, before=None) -> float:
    """Median wall time (s) of ``repeats`` fresh processes; ``before()`` runs ahead of each, untimed."""
    times = []
    for _ in range(repeats):
        if before is not None:
            before()
        start = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True, env=env)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="medrue")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", metavar="REV", help="also time the code of this git revision (e.g. HEAD~5)")
    parser.add_argument("--only", help="comma-separated subset of: select, plan, identifiability, calibrate")
    options = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cache = work / "cache"
        shutil.copytree(REPO / "src" / "wrenchcal", work / "new" / "wrenchcal", ignore=shutil.ignore_patterns("__pycache__"))
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(work / "new")], check=True)  # no first run pays for the bytecode
        env = dict(os.environ, WRENCHCAL_CACHE=str(cache), PYTHONPATH=str(work / "new"))
        env.pop("WRENCHCAL_NO_CACHE", None)
        robot = ["--robot", options.robot]
        new = [sys.executable, "-c", CLI]
        subprocess.run(new + ["plan", *robot, "--n", "60", "--seed", "1", "--out", str(work / "rec_plan.csv"), "--no-cache"], check=True, capture_output=True, env=env)
        subprocess.run(new + ["simulate-recording", *robot, "--plan", str(work / "rec_plan.csv"), "--out", str(work / "rec.csv"), "--seed", "2"], check=True, capture_output=True, env=env)
        commands = {
            "select": ["select", *robot, "--index", "O1", "--n", "100", "--out", str(work / "sel.csv")],
            "plan": ["plan", *robot, "--n", "60", "--out", str(work / "plan.csv")],
            "identifiability": ["identifiability", *robot],
            "calibrate": ["calibrate", *robot, "--data", str(work / "rec.csv"), "--out", str(work / "cal.json")],
        }
        if options.only:
            commands = {name: commands[name] for name in options.only.split(",")}

        old_env = None
        if options.baseline:
            old = work / "baseline"
            old.mkdir()
            archive = subprocess.run(["git", "-C", str(REPO), "archive", options.baseline, "src"], check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(old / "src")], check=True)
            old_env = dict(env, PYTHONPATH=str(old / "src"))

        def empty_cache() -> None:
            shutil.rmtree(cache, ignore_errors=True)

        print(f"cores: {os.cpu_count()}  load average: {os.getloadavg()[0]:.2f}  robot: {options.robot}  median of {options.repeats} processes each")
        python = wall([sys.executable, "-c", "pass"], env, options.repeats)
        imported = wall([sys.executable, "-c", "import wrenchcal"], env, options.repeats)
        help_ = wall(new + ["--help"], env, options.repeats)
        print(f"python start-up {python:.2f} s; import wrenchcal {imported:.2f} s whole process ({imported - python:.2f} s over Python's start-up; target 0.30 s); wrenchcal --help {help_:.2f} s")
        header = f"{'command':<16}" + (f"{'baseline':>10}" if old_env else "") + f"{'no-cache':>10}{'cold':>8}{'warm':>8}{'no-cache/warm':>15}{'target warm/cold':>18}{'entries':>10}"
        print(header)
        for name, args in commands.items():
            row = f"{name:<16}"
            if old_env is not None:
                row += f"{wall(new + args, old_env, options.repeats):>9.2f}s"
            uncached = wall(new + args + ["--no-cache"], env, options.repeats)
            cold = wall(new + args, env, options.repeats, before=empty_cache)
            warm = wall(new + args, env, options.repeats)  # the last cold run filled the cache
            target = TARGETS_S.get(name)
            verdict = "" if target is None else f"{target[0]:.1f}/{target[1]:.1f} s {'OK' if warm <= target[0] and cold <= target[1] else 'OVER'}"
            size = sum(p.stat().st_size for p in cache.glob("*.npz")) / 2**20  # this command's entries: the cold runs emptied the folder
            row += f"{uncached:>9.2f}s{cold:>7.2f}s{warm:>7.2f}s{uncached / warm:>14.2f}x{verdict:>18}{size:>7.0f} MiB"
            print(row, flush=True)


if __name__ == "__main__":
    main()

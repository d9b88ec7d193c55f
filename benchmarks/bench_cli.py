"""Whole-process wall times of the commands that build pools, with and without the pool cache.

Targets (issue 12, a quiet 2-core machine): with a warm cache `select --index O1
--n 100` <= 1.5 s, `plan --n 60` <= 2 s, `calibrate` (60 poses) <= 1 s; cold
<= 4 s; `import wrenchcal` <= 0.3 s. Every figure is the median of --repeats
runs of a fresh process (`python -c "from wrenchcal.console import main; main()"`,
what the `wrenchcal` script runs: one BLAS thread unless the environment sets one;
a baseline without `wrenchcal.console` runs `wrenchcal.cli.main`, as its script
did), measured in this one run:

* no-cache: `--no-cache`, the behaviour before the cache (pools sampled, Jacobians computed);
* cold: the cache folder emptied before every run (sample, compute and write the entries);
* warm: after one run has filled the cache;
* --baseline REV: the same commands on the code of git revision REV (extracted
  with `git archive` to a temporary folder), with the same cache folder: its keys
  cover the package source, so an untimed first run fills the cache with its own
  entries and the figure is a warm one of the old code (a revision older than the
  cache, no cache at all). The baseline's runs alternate with the warm runs of the
  new code, and the last column is the median of those paired ratios (new/old):
  the machine's speed drifts between runs, and a pair sees the same drift.

The code timed is a copy of this checkout's src/ taken at the start (PYTHONPATH),
so that edits made meanwhile neither change the figures nor the cache keys (which
cover the package's source); the cache folder is a temporary one
(WRENCHCAL_CACHE), never the user's.

    python benchmarks/bench_cli.py [--robot medrue] [--repeats 3] [--baseline REV] [--only select,plan]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

REPO = Path(__file__).resolve().parents[1]
CLI = "import sys\ntry:\n    from wrenchcal.console import main\nexcept ImportError:\n    from wrenchcal.cli import main\nsys.exit(main())"
#: In one process: CPU seconds of sampling Ω, of its analysis, and of the cache's own work (miss: compute + store; hit: load + verify).
STAGES = """
import sys, time
import numpy as np
from wrenchcal import cache
from wrenchcal.jacobian import analyse_pool
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools, pool_generator

robot = get_robot(sys.argv[1])
def cpu(f):
    t = time.process_time(); out = f(); return time.process_time() - t, out
sample, (whole, _) = cpu(lambda: make_pools(robot, None, pool_generator(0)))
analyse, _ = cpu(lambda: analyse_pool(robot, whole))
miss_pools, _ = cpu(lambda: cache.make_pools(robot, None, pool_generator(0)))
miss_analysis, _ = cpu(lambda: cache.analyse_pool(robot, whole))
hit_pools, _ = cpu(lambda: cache.make_pools(robot, None, pool_generator(0)))
hit_analysis, _ = cpu(lambda: cache.analyse_pool(robot, whole))
print(f"in one process, CPU s: sample Ω ({len(whole)}) {sample:.2f}, Jacobian + identifiability + blocks {analyse:.2f}; "
      f"cache miss (the same + store) {miss_pools:.2f} + {miss_analysis:.2f}, store overhead {miss_pools + miss_analysis - sample - analyse:.2f}; "
      f"cache hit (load + verify) {hit_pools:.2f} + {hit_analysis:.2f}")
"""
TARGETS_S = {"select": (1.5, 4.0), "plan": (2.0, 4.0), "calibrate": (1.0, 4.0), "calibrate --no-figures": (1.0, 4.0)}  # (warm, cold)


class Timing(NamedTuple):
    """Medians over the repeats: wall time and the child's CPU time (user + system), s."""

    wall: float
    cpu: float

    def __str__(self) -> str:
        return f"{self.wall:.2f} ({self.cpu:.2f})"


def timed(args: list[str], env: dict[str, str], repeats: int, before=None) -> Timing:
    """Wall and CPU time of ``repeats`` fresh processes; ``before()`` runs ahead of each, untimed.

    The CPU time (``RUSAGE_CHILDREN``) hardly depends on what else the machine
    runs; the wall time does (see the load average printed first).
    """
    walls, cpus = [], []
    for _ in range(repeats):
        if before is not None:
            before()
        used = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True, env=env)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - used.ru_utime + after.ru_stime - used.ru_stime)
    return Timing(statistics.median(walls), statistics.median(cpus))


def timed_pairs(args: list[str], old_env: dict[str, str], env: dict[str, str], repeats: int) -> tuple[Timing, Timing, float]:
    """The baseline and the new code, warm, timed alternately: their medians and the median of the ``repeats`` ratios new/old.

    One untimed baseline run first fills the baseline's own cache entries (the cold
    runs emptied the folder). Alternating puts a drift of the machine's speed on
    both sides of every pair (seen here: ±30% between identical runs).
    """
    subprocess.run(args, check=True, capture_output=True, env=old_env)
    olds, news = [], []
    for _ in range(repeats):
        olds.append(timed(args, old_env, 1))
        news.append(timed(args, env, 1))
    ratios = [n.wall / o.wall for o, n in zip(olds, news)]
    old = Timing(statistics.median(t.wall for t in olds), statistics.median(t.cpu for t in olds))
    new = Timing(statistics.median(t.wall for t in news), statistics.median(t.cpu for t in news))
    return old, new, statistics.median(ratios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="medrue")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", metavar="REV", help="also time the code of this git revision (e.g. HEAD~5)")
    parser.add_argument("--only", help="comma-separated subset of: select, 'select --index I', plan, 'plan --index I', identifiability, calibrate, 'calibrate --no-figures'")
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
            "select --index I": ["select", *robot, "--index", "I", "--n", "100", "--out", str(work / "sel_I.csv")],  # issue 11: within 2x of O1
            "plan": ["plan", *robot, "--n", "60", "--out", str(work / "plan.csv")],
            "plan --index I": ["plan", *robot, "--index", "I", "--n", "60", "--out", str(work / "plan_I.csv")],
            "identifiability": ["identifiability", *robot],
            "calibrate": ["calibrate", *robot, "--data", str(work / "rec.csv"), "--out", str(work / "cal.json")],
            "calibrate --no-figures": ["calibrate", *robot, "--data", str(work / "rec.csv"), "--out", str(work / "cal_nf.json"), "--no-figures"],  # the option is new in session 8: a baseline before it fails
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
        python = timed([sys.executable, "-c", "pass"], env, options.repeats)
        imported = timed([sys.executable, "-c", "import wrenchcal"], env, options.repeats)
        help_ = timed(new + ["--help"], env, options.repeats)
        print(f"seconds, wall (CPU): python start-up {python}; python -c 'import wrenchcal' {imported}, {imported.wall - python.wall:.2f} over the start-up (target 0.30); wrenchcal --help {help_}")
        subprocess.run([sys.executable, "-c", STAGES, options.robot], check=True, env=dict(env, WRENCHCAL_CACHE=str(work / "stages-cache")))
        header = f"{'command':<18}" + (f"{'baseline':>14}" if old_env else "") + f"{'no-cache':>14}{'cold':>14}{'warm':>14}{'no-cache/warm':>15}{'target warm/cold':>20}{'entries':>10}"
        print(header + (f"{'warm/baseline, paired':>24}" if old_env else ""))
        for name, args in commands.items():
            uncached = timed(new + args + ["--no-cache"], env, options.repeats)
            cold = timed(new + args, env, options.repeats, before=empty_cache)
            size = sum(p.stat().st_size for p in cache.glob("*.npz")) / 2**20  # this command's entries: the cold runs emptied the folder
            baseline, paired = "", ""
            if old_env is None:
                warm = timed(new + args, env, options.repeats)  # the last cold run filled the cache
            else:
                try:
                    old_timing, warm, paired_ratio = timed_pairs(new + args, old_env, env, options.repeats)
                    baseline, paired = str(old_timing), f"{paired_ratio:.2f}x"
                except subprocess.CalledProcessError:  # an option the baseline does not have
                    warm = timed(new + args, env, options.repeats)
                    baseline, paired = "n/a", "n/a"
            target = TARGETS_S.get(name)
            verdict = "" if target is None else f"{target[0]:.1f}/{target[1]:.1f} s {'OK' if warm.wall <= target[0] and cold.wall <= target[1] else 'OVER'}"
            ratio = f"{uncached.wall / warm.wall:.2f}x ({uncached.cpu / warm.cpu:.2f}x)"
            row = f"{name:<18}" + (f"{baseline:>14}" if old_env else "")
            row += f"{str(uncached):>14}{str(cold):>14}{str(warm):>14}{ratio:>15}{verdict:>20}{size:>6.0f} MiB" + (f"{paired:>24}" if old_env else "")
            print(row, flush=True)


if __name__ == "__main__":
    main()

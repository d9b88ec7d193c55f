"""Wall time of `wrenchcal reproduce`: the --quick study and the full one, stage by stage.

Targets (issue: simulation study): --quick <= 2 min; the full study (all five
indices and the task index I, the five noise levels, K = 20 Monte Carlo robots)
<= 15 min, on a 2-core machine. ``--compare`` also times each study without index I
(the paper's O1-O5 only, as before issue 11) in the same run and prints the ratio.

    python benchmarks/bench_study.py [--skip-full] [--compare]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from wrenchcal.report.study_report import write_study
from wrenchcal.robots import MedRUE
from wrenchcal.observability import INDEX_NAMES
from wrenchcal.study import QUICK, StudySettings, run_study


def run(label: str, settings: StudySettings, target_s: float) -> float:
    """Run and write one study; print its stage times; return the total wall time, s."""
    start = time.perf_counter()
    study = run_study(MedRUE(), settings)
    with tempfile.TemporaryDirectory() as folder:
        write_start = time.perf_counter()
        write_study(study, Path(folder))
        write_s = time.perf_counter() - write_start
    total = time.perf_counter() - start
    print(f"{label}: total {total:.1f} s (target {target_s:.0f} s) {'OK' if total <= target_s else 'OVER'}")
    for name, seconds in study.times.seconds.items():
        print(f"    {name:28s} {seconds:8.2f} s")
    print(f"    {'writing files':28s} {write_s:8.2f} s")
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-full", action="store_true", help="time only the --quick study")
    parser.add_argument("--compare", action="store_true", help="also time each study without index I (O1-O5 only) and print the ratio")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}")
    presets = [("--quick", QUICK, 120.0)]
    if not args.skip_full:
        presets.append(("full (40,000 pool, 5 noise levels, K = 20)", replace(StudySettings(), monte_carlo=20), 900.0))
    for label, settings, target_s in presets:
        with_i = run(f"{label}, O1-O5 and I", settings, target_s)
        if args.compare:
            without = run(f"{label}, O1-O5 only", replace(settings, indices=INDEX_NAMES), target_s)
            print(f"{label}: with I / without I = {with_i / without:.2f} ({with_i:.1f} s / {without:.1f} s)")


if __name__ == "__main__":
    main()

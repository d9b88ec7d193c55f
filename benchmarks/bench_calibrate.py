"""Speed of `wrenchcal calibrate` on a serial arm: 60 poses × 30 samples.

Target (issue: serial arms): calibrate of 60 poses × 30 samples <= 3 s on a
2-core machine. Prints the wall time of the whole command (median of repeats),
the same run's baseline — the command's fixed start-up cost, `wrenchcal
--version` — and the in-process stage times of one run.

    python benchmarks/bench_calibrate.py [--robot ur5e] [--poses 60] [--samples 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def wall(command: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5e")
    parser.add_argument("--poses", type=int, default=60)
    parser.add_argument("--samples", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    exe = ["wrenchcal"]
    print(f"cores: {os.cpu_count()}  load average: {os.getloadavg()[0]:.2f}  robot: {args.robot}  {args.poses} poses x {args.samples} samples")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        subprocess.run(exe + ["plan", "--robot", args.robot, "--n", str(args.poses), "--pool-size", "4000", "--out", str(d / "plan.csv")], check=True, capture_output=True)
        subprocess.run(exe + ["simulate-recording", "--robot", args.robot, "--plan", str(d / "plan.csv"), "--out", str(d / "rec.csv"), "--samples", str(args.samples)], check=True, capture_output=True)
        startup = wall(exe + ["--version"], args.repeats)
        command = wall(exe + ["calibrate", "--robot", args.robot, "--data", str(d / "rec.csv"), "--out", str(d / "cal.json")], args.repeats)
        print(f"calibrate command        median {command:6.2f} s   target 3.00 s  {'OK' if command <= 3.0 else 'OVER'}")
        print(f"baseline: start-up only  median {startup:6.2f} s   (calibrate is {command / startup:.1f}x the start-up)")
        # stage times, in process
        stages: dict[str, float] = {}
        start = time.perf_counter()
        from wrenchcal.calibrate import CalibrateSettings, calibrate, prepare, select_parameters
        from wrenchcal.recording import read_recording
        from wrenchcal.robots import get_robot

        stages["imports"] = time.perf_counter() - start
        robot = get_robot(args.robot)
        t = time.perf_counter()
        data = prepare(read_recording(d / "rec.csv", robot), robot)
        stages["read + prepare"] = time.perf_counter() - t
        t = time.perf_counter()
        selection = select_parameters(robot, CalibrateSettings(), "all")
        stages["identifiable set + reasons"] = time.perf_counter() - t
        t = time.perf_counter()
        outcome = calibrate(robot, data, free=selection.free)
        stages["fits (GN, robust, final)"] = time.perf_counter() - t
        t = time.perf_counter()
        from wrenchcal.calibrate import predicted_accuracy

        predicted_accuracy(robot, outcome.p, outcome.free, outcome.covariance, 0)
        stages["predicted accuracy"] = time.perf_counter() - t
        for name, seconds in stages.items():
            print(f"    {name:28s} {seconds:6.2f} s")


if __name__ == "__main__":
    main()

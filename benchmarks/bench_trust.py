"""Monte Carlo of trust (issue 10): how often does a calibration leave the robot worse, and does the verdict say so?

For each case (robot, poses, samples per pose) and each of K simulated robots
(drawn from the robot's tolerances, ``wrenchcal.simulate.tolerance_parameters``),
a recording of the same DETMAX plan is simulated and calibrated with the prior
(the default) and with ``prior=False``. Against the simulated truth, over the
first 1,000 configurations of the robot's target workspace:

* the true RMS TCP position error (and orientation error) of the drawing and of
  the calibration: the share of robots made worse;
* the verdict against the truth: "improves" when the truth got worse must never happen;
* coverage: the share of (fitted parameter, robot) pairs whose 95% interval holds the truth.

Usage::

    python benchmarks/bench_trust.py                 # MedRUE 15 x 1, 15 x 5, UR5e 30 x 5, K = 50 each
    python benchmarks/bench_trust.py --robots 10     # quicker
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import wrenchcal
from wrenchcal.calibrate import CalibrateSettings, accuracy_pools, calibrate_recording, select_parameters
from wrenchcal.errors import CalibrationFailed
from wrenchcal.plan import make_plan
from wrenchcal.rotations import rotation_angle
from wrenchcal.simulate import simulate_plan


def position_rms(robot: wrenchcal.Robot, q: np.ndarray, p_model: np.ndarray, p_true: np.ndarray) -> float:
    """True RMS TCP position error of ``p_model`` against ``p_true`` over ``q``, mm."""
    d = robot.forward(q, p_model).position - robot.forward(q, p_true).position
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))) * 1e3)


def orientation_rms(robot: wrenchcal.Robot, q: np.ndarray, p_model: np.ndarray, p_true: np.ndarray) -> float:
    """True RMS tool orientation error of ``p_model`` against ``p_true`` over ``q``, deg (nan for a robot without orientations)."""
    a, b = robot.forward(q, p_model).rotation, robot.forward(q, p_true).rotation
    if a is None or b is None:
        return float("nan")
    return float(np.sqrt(np.mean(np.degrees(rotation_angle(np.einsum("nji,njk->nik", a, b))) ** 2)))


def run_case(robot_name: str, n: int, samples: int, robots: int, seed: int) -> dict[str, object]:
    """One case: K robots, with and without the prior."""
    robot = wrenchcal.get_robot(robot_name)
    plan = make_plan(robot, n, "O1", seed, pool_size=4000)
    selection = select_parameters(robot, CalibrateSettings(seed=0), "all")
    target = accuracy_pools(robot, 0)[1].q[:1000]
    rows = {True: [], False: []}
    covered = total = 0
    for k in range(robots):
        sim = simulate_plan(robot, plan.q, plan.config_ids, samples=samples, seed=seed * 1000 + k)
        drawing = position_rms(robot, target, robot.params.nominal, sim.p_actual)
        drawing_o = orientation_rms(robot, target, robot.params.nominal, sim.p_actual)
        for prior in (True, False):
            try:
                cal = calibrate_recording(robot, sim.recording, prior=prior, selection=selection)
            except CalibrationFailed:
                rows[prior].append((drawing, np.nan, "failed", drawing_o, np.nan))
                continue
            calibrated_o = orientation_rms(robot, target, cal.p, sim.p_actual)
            rows[prior].append((drawing, position_rms(robot, target, cal.p, sim.p_actual), cal.verdict.verdict, drawing_o, calibrated_o))
            if prior:
                truth = np.concatenate([sim.p_actual, sim.mean_bias])
                free = cal.outcome.free
                lo, hi = cal.outcome.interval_95[free, 0], cal.outcome.interval_95[free, 1]
                covered += int(np.sum((truth[free] >= lo) & (truth[free] <= hi)))
                total += len(free)
    out: dict[str, object] = {"case": f"{robot_name} n={n} x {samples}", "coverage": covered / max(total, 1)}
    for prior, label in ((True, "prior"), (False, "no_prior")):
        r = rows[prior]
        ok = [x for x in r if x[2] != "failed"]
        worse = [x for x in ok if x[1] > x[0]]
        verdicts = [x[2] for x in ok]
        out[label] = {
            "robots": len(r),
            "failed": len(r) - len(ok),
            "worse": len(worse),
            "median_drawing_mm": float(np.median([x[0] for x in ok])) if ok else float("nan"),
            "median_calibrated_mm": float(np.median([x[1] for x in ok])) if ok else float("nan"),
            "verdicts": {v: verdicts.count(v) for v in sorted(set(verdicts))},
            "improves_but_worse": sum(1 for x in worse if x[2] == "improves"),
            "orientation_worse": sum(1 for x in ok if x[4] > x[3]),
            "median_orientation_deg": (float(np.median([x[3] for x in ok])), float(np.median([x[4] for x in ok]))) if ok else (float("nan"), float("nan")),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=50, help="simulated robots per case")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--case", action="append", help="robot:n:samples (repeatable); default medrue:15:1, medrue:15:5, ur5e:30:5")
    args = parser.parse_args()
    cases = args.case or ["medrue:15:1", "medrue:15:5", "ur5e:30:5"]
    for case in cases:
        name, n, samples = case.split(":")
        start = time.perf_counter()
        result = run_case(name, int(n), int(samples), args.robots, args.seed)
        print(f"\n{result['case']}  ({time.perf_counter() - start:.0f} s, coverage of 95% intervals with the prior: {result['coverage']:.1%})")
        for label in ("prior", "no_prior"):
            r = result[label]
            assert isinstance(r, dict)
            print(
                f"  {label:9s} robots {r['robots']:3d}  failed {r['failed']:2d}  worse than drawing {r['worse']:3d} ({r['worse'] / max(r['robots'] - r['failed'], 1):.0%})"
                f"  median drawing {r['median_drawing_mm']:.3f} mm -> {r['median_calibrated_mm']:.3f} mm  verdicts {r['verdicts']}  'improves' but worse: {r['improves_but_worse']}"
                f"  orientation: worse {r['orientation_worse']}, median {r['median_orientation_deg'][0]:.4f} -> {r['median_orientation_deg'][1]:.4f} deg"
            )


if __name__ == "__main__":
    main()

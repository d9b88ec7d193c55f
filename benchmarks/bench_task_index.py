"""Index I as the predicted error (issue 11): O1's design against I's, and the cost of sizing with both.

Part 1 (``--skip-select`` to leave out): the MedRUE's pool Ω (``--pool-size``,
default the robot's 40,000) and its Ω_t, the paper's model (robot parameters, no
bias) and the paper's noise (σ = 1/3 N and 0.2/3 N·m, 100 samples per pose:
``simulate.NoiseModel``), ``--n`` poses. DETMAX on O1 (the paper's unweighted
rows) and on I (:func:`wrenchcal.task_criterion.task_criterion` with that noise
and the MedRUE's tolerances); each design's predicted RMS TCP position error over
Ω_t from the full posterior, computed directly
(:func:`wrenchcal.task_criterion.posterior_rms`), the part a recording lowers
(``√φ``) and the floor, and their ratios O1 / I.

Part 2 (``--skip-sizing`` to leave out): ``plan --target-accuracy``'s sizing on the
plan's pool (``--sizing-pool-size``, default 40,000) for the MedRUE's position:
O1 only (as before this change) and O1 with the I curve for comparison, timed in
the same run (CPU and wall), with the I curve's predictions against O1's at 50
samples per pose.

    python benchmarks/bench_task_index.py [--pool-size N] [--n 100] [--sizing-pool-size N]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def timed(call):
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def select_part(pool_size: int | None, n: int, seed: int) -> None:
    from wrenchcal.cache import analyse_pool, make_pools
    from wrenchcal.design import select_configurations
    from wrenchcal.robots import get_robot
    from wrenchcal.simulate import NoiseModel
    from wrenchcal.task_criterion import posterior_rms, task_criterion
    from wrenchcal.workspace import pool_generator

    robot = get_robot("medrue")
    whole, target = make_pools(robot, pool_size, pool_generator(seed))
    _, blocks = analyse_pool(robot, whole)
    noise = NoiseModel()
    print(f"MedRUE: pool {len(whole.q)}, Ω_t {len(target.q)}, n = {n}, {blocks.blocks.shape[2]} identifiable parameters; "
          f"paper's noise σ_F = {noise.sigma[0]:.4g} N, σ_T = {noise.sigma[3]:.4g} N·m, {noise.samples} samples per pose")
    criterion, t_crit, c_crit = timed(lambda: task_criterion(robot, "I", target.q, blocks, whole.q, augmented=False, sigma=noise.sigma, samples=noise.samples))
    o1, t_o1, c_o1 = timed(lambda: select_configurations(blocks.blocks, n, "O1"))
    task, t_i, c_i = timed(lambda: select_configurations(criterion.blocks, n, "I", target=criterion.target, prior=criterion.prior))
    print(f"criterion built in {t_crit:.2f} s wall / {c_crit:.2f} s CPU; DETMAX O1 {t_o1:.2f} s / {c_o1:.2f} s CPU, I {t_i:.2f} s / {c_i:.2f} s CPU")
    print(f"{'design':8s} {'predicted Ω_t RMS (mm)':>24s} {'identified part √φ (mm)':>24s} {'floor (mm)':>11s}")
    values = {}
    for name, result in (("O1", o1), ("I", task)):
        total = posterior_rms(robot, "I", target.q, whole.q[result.indices], augmented=False, sigma=noise.sigma, samples=noise.samples)
        part = float(np.sqrt(criterion.phi(result.indices)))
        values[name] = (total, part)
        print(f"{name:8s} {total:24.4f} {part:24.4f} {criterion.floor:11.4f}")
    print(f"ratio O1 / I: predicted RMS {values['O1'][0] / values['I'][0]:.3f}x, identified part {values['O1'][1] / values['I'][1]:.3f}x")
    print(f"check: I's sqrt(phi + floor^2) = {criterion.predicted_rms(task.value):.6f} mm against the direct posterior {values['I'][0]:.6f} mm")


def sizing_part(pool_size: int, seed: int) -> None:
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, accuracy_pools, select_parameters
    from wrenchcal.plan import plan_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.sizing import DESIGN_SAMPLES, size_recording
    from wrenchcal.task_criterion import task_criterion

    robot = get_robot("medrue")
    pool_q = plan_pool(robot, pool_size, seed)
    free = select_parameters(robot, CalibrateSettings(seed=seed), "all", explain=False).free
    target_q = accuracy_pools(robot, seed)[1].q[:1000]
    scaled = recording_scaled_blocks(robot, pool_q, free)
    print(f"\nsizing, MedRUE position, plan pool {len(pool_q)}, {len(target_q)} targets, {len(free)} parameters (cache warm after the first call)")
    only, t_only, c_only = timed(lambda: size_recording(robot, 1.0, "position", pool_q, target_q, free, scaled.blocks, seed))

    def with_i():
        criterion = task_criterion(robot, "I", target_q, scaled, pool_q, augmented=True, samples=DESIGN_SAMPLES)
        return size_recording(robot, 1.0, "position", pool_q, target_q, free, scaled.blocks, seed, compare="I", criteria={"I": criterion})

    both, t_both, c_both = timed(with_i)
    print(f"O1 only: {t_only:.1f} s wall, {c_only:.1f} s CPU; O1 + I curve: {t_both:.1f} s wall, {c_both:.1f} s CPU "
          f"(x{t_both / t_only:.2f} wall, x{c_both / c_only:.2f} CPU)")
    assert [r.predicted for r in only.rows] == [r.predicted for r in both.rows], "the O1 rows must not change"
    print(f"{'poses':>6s} {'O1 (mm)':>9s} {'I (mm)':>9s} {'O1 / I':>7s}   ({DESIGN_SAMPLES} samples per pose)")
    for a, b in zip(both.rows, both.comparison):
        if a.samples == DESIGN_SAMPLES:
            print(f"{a.n:6d} {a.predicted:9.4f} {b.predicted:9.4f} {a.predicted / b.predicted:7.3f}")
    print(f"floor {both.floor:.4f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pool-size", type=int, default=None)
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--sizing-pool-size", type=int, default=40000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-select", action="store_true")
    parser.add_argument("--skip-sizing", action="store_true")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}; load average {os.getloadavg()[0]:.2f} (1 min)")
    if not args.skip_select:
        select_part(args.pool_size, args.n, args.seed)
    if not args.skip_sizing:
        sizing_part(args.sizing_pool_size, args.seed)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()

"""Poses beyond the pool (issue 11): what ``select --refine`` gains over the pool-only designs.

The MedRUE's pool Ω (``--pool-size``, default the robot's 40,000) and its Ω_t, the
paper's model (robot parameters, no bias) and the paper's noise (σ = 1/3 N and
0.2/3 N·m, 100 samples per pose: ``simulate.NoiseModel``), ``--n`` poses (default
100). Designs, each timed (wall and CPU, same run):

* O1: DETMAX on O1 (the paper's unweighted rows), then O1 + refine;
* I: DETMAX on index I (:func:`wrenchcal.task_criterion.task_criterion` with that
  noise and the MedRUE's tolerances as prior, the criterion ``select --index I``
  minimises), then I + refine (:func:`wrenchcal.refine.refine_robot_design` on the
  same criterion).

For each design it prints three predictions over Ω_t, mm: the predicted RMS TCP
position error from the full posterior (:func:`wrenchcal.task_criterion.posterior_rms`),
its part a recording lowers (``√φ``, index I's value) and the Cramér–Rao RMS without
prior on the identifiable parameters (the study's ``crb`` prediction,
:func:`wrenchcal.refine.predicted_target_rms`), and the ratios O1 / design.

    python benchmarks/bench_refine.py [--pool-size N] [--n 100] [--seed 0] [--max-iterations 200]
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pool-size", type=int, default=None, help="configurations of Ω (default: the MedRUE's 40,000)")
    parser.add_argument("--n", type=int, default=100, help="poses per design")
    parser.add_argument("--seed", type=int, default=0, help="the pools' seed (select --seed)")
    parser.add_argument("--max-iterations", type=int, default=200, help="RefineSettings.max_iterations")
    args = parser.parse_args()

    from wrenchcal.cache import analyse_pool, make_pools
    from wrenchcal.design import select_configurations
    from wrenchcal.jacobian import position_task_weight
    from wrenchcal.refine import Criterion, RefineSettings, predicted_target_rms, refine_robot_design, wrench_block_function
    from wrenchcal.robots import get_robot
    from wrenchcal.simulate import NoiseModel
    from wrenchcal.task_criterion import posterior_rms, task_criterion
    from wrenchcal.workspace import pool_generator

    print(f"cores: os.cpu_count() = {os.cpu_count()}; numpy {np.__version__}; load average {os.getloadavg()[0]:.2f} (1 min)")
    robot = get_robot("medrue")
    (whole, target), t_pool, _ = timed(lambda: make_pools(robot, args.pool_size, pool_generator(args.seed)))
    (_, blocks), t_jac, _ = timed(lambda: analyse_pool(robot, whole))
    noise = NoiseModel()
    sigma_mean = noise.sigma / np.sqrt(noise.samples)
    print(
        f"MedRUE: pool {len(whole.q)}, Ω_t {len(target.q)}, n = {args.n}, {blocks.blocks.shape[2]} identifiable parameters; paper's noise "
        f"σ_F = {noise.sigma[0]:.4g} N, σ_T = {noise.sigma[3]:.4g} N·m, {noise.samples} samples per pose (pools {t_pool:.1f} s, Jacobian {t_jac:.1f} s, cache permitting)"
    )
    criterion, t_crit, c_crit = timed(lambda: task_criterion(robot, "I", target.q, blocks, whole.q, augmented=False, sigma=noise.sigma, samples=noise.samples))
    crb_weight = position_task_weight(robot, target.q, blocks)
    wrench_blocks = wrench_block_function(robot, blocks.free, blocks.scale)
    settings = RefineSettings(max_iterations=args.max_iterations)

    def predictions(q: np.ndarray) -> tuple[float, float, float]:
        total = posterior_rms(robot, "I", target.q, q, augmented=False, sigma=noise.sigma, samples=noise.samples)
        rows = criterion.rows(wrench_blocks(q))
        stacked = rows.reshape(-1, rows.shape[2])
        identified = float(np.sqrt(np.trace(np.linalg.solve(stacked.T @ stacked + np.diag(criterion.prior), criterion.target))))
        return total, identified, 1e3 * predicted_target_rms(wrench_blocks(q), crb_weight, sigma_mean)

    o1, t_o1, c_o1 = timed(lambda: select_configurations(blocks.blocks, args.n, "O1"))
    o1_refined, t_o1r, c_o1r = timed(lambda: refine_robot_design(robot, whole.q[o1.indices], wrench_blocks, Criterion("O1"), settings=settings))
    task, t_i, c_i = timed(lambda: select_configurations(criterion.blocks, args.n, "I", target=criterion.target, prior=criterion.prior))
    task_refined, t_ir, c_ir = timed(
        lambda: refine_robot_design(robot, whole.q[task.indices], lambda q: criterion.rows(wrench_blocks(q)), Criterion("I", criterion.target, criterion.prior), settings=settings)
    )
    print(f"index I's criterion built in {t_crit:.2f} s wall / {c_crit:.2f} s CPU")
    rows = [
        ("O1", whole.q[o1.indices], t_o1, c_o1, f"DETMAX, {o1.iterations} iterations"),
        ("O1 + refine", o1_refined.q, t_o1r, c_o1r, f"{o1_refined.iterations} iterations, {o1_refined.moved_poses} poses moved; O1 {o1_refined.value_start:.5g} -> {o1_refined.value:.5g}"),
        ("I", whole.q[task.indices], t_i, c_i, f"DETMAX, {task.iterations} iterations"),
        ("I + refine", task_refined.q, t_ir, c_ir, f"{task_refined.iterations} iterations, {task_refined.moved_poses} poses moved; √φ {task_refined.value_start:.5g} -> {task_refined.value:.5g} mm"),
    ]
    figures = {name: predictions(q) for name, q, *_ in rows}
    base = figures["O1"]
    print("predicted over Ω_t, mm: posterior RMS (tolerance prior, all 49 parameters) | its part a recording lowers √φ | Cramér–Rao RMS, no prior (identifiable)")
    print(f"{'design':12s} {'posterior':>10s} {'√φ':>8s} {'CRB':>8s}   {'O1/design: posterior':>20s} {'√φ':>6s} {'CRB':>6s}   {'wall/s':>7s} {'CPU/s':>7s}  note")
    for name, _, wall, cpu, note in rows:
        total, identified, crb = figures[name]
        print(
            f"{name:12s} {total:10.4f} {identified:8.4f} {crb:8.4f}   {base[0] / total:20.3f} {base[1] / identified:6.3f} {base[2] / crb:6.3f}   {wall:7.2f} {cpu:7.2f}  {note}"
        )
    for name, result, pool_only in (("O1", o1_refined, "O1"), ("I", task_refined, "I")):
        moves = np.abs(result.joint_moves(robot.joints.to_si))
        print(
            f"{name} + refine over {pool_only}: criterion ratio {result.ratio:.4f}; largest joint move " + ", ".join(f"{c} {v:.2f}" for c, v in zip(robot.joints.columns, moves.max(axis=0)))
            + f"; stop: {result.stop_reason}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()

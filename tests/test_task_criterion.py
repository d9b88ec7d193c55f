"""Index I / I_orient as the predicted error (issue 11): the criterion, sizing per index, and bad combinations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main

POOL = ["--pool-size", "300", "--no-cache"]


def one_error_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error:")]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    return lines[0]


def direct_rms(robot, design_q, target_q, sigma, samples, augmented: bool, orientation: bool = False) -> float:
    """The posterior's predicted RMS over the targets, written out: every parameter, mean over targets of tr(P_i Σ P_iᵀ)."""
    from wrenchcal.tool_orientation import tool_angular_jacobian

    p0 = robot.params.nominal
    jac = robot.jacobians(design_q, p0).d_wrench  # (n, 6, P)
    if augmented:
        jac = np.concatenate([jac, np.broadcast_to(np.eye(6), (len(design_q), 6, 6))], axis=2)
    k = jac.shape[2]
    prior_sigma = robot.tolerances.sigma(robot.params)[:k].copy()
    m = robot.params.index["m"]
    prior_sigma[m] = max(prior_sigma[m], p0[m])  # calibrate's prior widens the mass's to the start mass
    information = samples * sum(block.T @ np.diag(np.asarray(sigma) ** -2.0) @ block for block in jac)
    cov = np.linalg.inv(information + np.diag(prior_sigma**-2.0))
    if orientation:
        task, factor = tool_angular_jacobian(robot, target_q, p0), 180.0 / math.pi
    else:
        task, factor = robot.jacobians(target_q, p0).d_position, 1e3
    params = len(robot.params)
    mean_square = np.mean([np.trace(p @ cov[:params, :params] @ p.T) for p in task])
    return float(math.sqrt(mean_square)) * factor


@pytest.fixture(scope="module")
def medrue_select():
    """MedRUE pool of 300 and its Ω_t: select's blocks (robot parameters) and index I's criterion (paper's noise, 100 samples)."""
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.simulate import NoiseModel
    from wrenchcal.task_criterion import task_criterion
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot("medrue")
    whole, target = make_pools(robot, 300, pool_generator(0))
    _, blocks = analyse_pool(robot, whole)
    noise = NoiseModel()
    criterion = task_criterion(robot, "I", target.q, blocks, whole.q, augmented=False, sigma=noise.sigma, samples=noise.samples)
    return robot, whole.q, target.q, blocks, criterion, noise


def test_selected_designs_sqrt_phi_is_the_posteriors_predicted_rms(medrue_select) -> None:
    """DETMAX-I's value, with the floor, equals the full posterior's RMS over the targets; I's is below O1's."""
    from wrenchcal.design import select_configurations

    robot, pool_q, target_q, blocks, criterion, noise = medrue_select
    task = select_configurations(criterion.blocks, 12, "I", target=criterion.target, prior=criterion.prior)
    want = direct_rms(robot, pool_q[task.indices], target_q, noise.sigma, noise.samples, augmented=False)
    assert criterion.predicted_rms(task.value) == pytest.approx(want, rel=1e-9)
    assert criterion.unit == "mm" and 0.0 < criterion.floor < want
    o1 = select_configurations(blocks.blocks, 12, "O1")
    o1_rms = direct_rms(robot, pool_q[o1.indices], target_q, noise.sigma, noise.samples, augmented=False)
    assert criterion.predicted_rms(math.sqrt(criterion.phi(o1.indices))) == pytest.approx(o1_rms, rel=1e-9)
    assert want < o1_rms


def test_criterion_of_a_plan_includes_the_bias_and_orientation_on_an_arm() -> None:
    """(p, bias) blocks of a UR5e plan, I_orient: any design's sqrt(phi + floor²) is the posterior's orientation RMS (deg)."""
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, select_parameters
    from wrenchcal.robots import get_robot
    from wrenchcal.simulate import RecordingModel
    from wrenchcal.task_criterion import task_criterion
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot("ur5e")
    whole, target = make_pools(robot, 200, pool_generator(1))
    free = select_parameters(robot, CalibrateSettings(seed=1), "all", explain=False).free
    scaled = recording_scaled_blocks(robot, whole.q, free)
    criterion = task_criterion(robot, "I_orient", target.q[:60], scaled, whole.q, augmented=True, samples=7)
    rows = np.random.default_rng(3).choice(len(whole.q), 15, replace=False)
    want = direct_rms(robot, whole.q[rows], target.q[:60], RecordingModel().sigma, 7, augmented=True, orientation=True)
    assert criterion.unit == "deg"
    assert criterion.predicted_rms(math.sqrt(criterion.phi(rows))) == pytest.approx(want, rel=1e-9)
    np.testing.assert_allclose(criterion.rows(scaled.blocks[rows]), criterion.blocks[rows], rtol=1e-12, atol=0)


@pytest.mark.slow
def test_sizing_per_index_i_at_or_below_o1_and_consistent_with_the_criterion() -> None:
    """Sizing with I and O1 on one MedRUE pool: I's row at the design's samples is its criterion's prediction, at or below O1's."""
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, select_parameters
    from wrenchcal.plan import run_detmax
    from wrenchcal.robots import get_robot
    from wrenchcal.sizing import DESIGN_SAMPLES, size_recording
    from wrenchcal.task_criterion import task_criterion
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot("medrue")
    whole, target = make_pools(robot, 400, pool_generator(2))
    free = select_parameters(robot, CalibrateSettings(seed=2), "all", explain=False).free
    scaled = recording_scaled_blocks(robot, whole.q, free)
    criterion = task_criterion(robot, "I", target.q, scaled, whole.q, augmented=True, samples=DESIGN_SAMPLES)
    sizing = size_recording(robot, 1.0, "position", whole.q, target.q, free, scaled.blocks, 2, index="I", compare="O1", criteria={"I": criterion})
    assert sizing.index == "I" and {row.index for row in sizing.rows} == {"I"} and {row.index for row in sizing.comparison} == {"O1"}
    i_rows = {row.n: row.predicted for row in sizing.rows if row.samples == DESIGN_SAMPLES}
    o1_rows = {row.n: row.predicted for row in sizing.comparison if row.samples == DESIGN_SAMPLES}
    assert i_rows.keys() == o1_rows.keys() and len(i_rows) >= 5
    for n, predicted in i_rows.items():
        selection = run_detmax(criterion.blocks, n, "I", 2, None, criterion.target, criterion.prior)
        assert predicted == pytest.approx(criterion.predicted_rms(selection.value), rel=1e-8)  # one posterior, two computations
        assert predicted <= o1_rows[n] * (1 + 1e-9)
    columns = sizing.columns()
    assert columns["index"].count("I") == len(sizing.rows) and columns["index"].count("O1") == len(sizing.comparison)
    assert sum(columns["chosen"]) == (sizing.choice is not None)


@pytest.mark.slow
def test_plan_target_accuracy_with_index_i_writes_the_sizing_table_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    result = CliRunner().invoke(main, ["plan", "--index", "I", "--target-accuracy", "6.0", "--out", str(out), "--seed", "1", *POOL])
    assert result.exit_code == 0, result.output
    table = (tmp_path / "plan_sizing.csv").read_text().splitlines()
    header = next(line for line in table if not line.startswith("#"))
    assert header == "index,poses,samples,predicted_rms_mm,recording_time_s,chosen"
    indices = {line.split(",")[0] for line in table if not line.startswith("#")} - {"index"}
    assert indices == {"I", "O1"}
    assert (tmp_path / "plan_sizing.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    comments = [line for line in out.read_text().splitlines() if line.startswith("#")]
    assert any(line.startswith("# index: I = ") and " mm (DETMAX" in line for line in comments)
    assert any(line.startswith("# predicted RMS TCP position error over ") for line in comments)
    assert any(line.startswith("# target 6 mm RMS position: ") for line in comments)


@pytest.mark.parametrize(
    "args, message",
    [
        (["select", "--index", "O1", "--samples", "5", "--n", "20"], "--samples is used by --index I_orient or --index I only"),
        (["plan", "--index", "O2", "--samples", "5"], "--samples is used by --index I_orient or --index I only"),
        (["plan", "--index", "I", "--samples", "5", "--target-accuracy", "1.0"], "--target-accuracy chooses the samples per pose"),
        (["plan", "--robot", "ur5e", "--index", "I", "--target-accuracy", "0.05deg"], "give --target-accuracy in mm"),
        (["plan", "--robot", "ur5e", "--index", "I_orient", "--target-accuracy", "1.0"], "give --target-accuracy in degrees"),
        (["plan", "--index", "I", "--samples", "0"], "--samples"),
    ],
)
def test_bad_combinations_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "out.csv"
    result = CliRunner().invoke(main, [*args, "--out", str(out), *POOL])
    assert message in one_error_line(result)
    assert list(tmp_path.iterdir()) == []

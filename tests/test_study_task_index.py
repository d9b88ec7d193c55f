"""The task index I in the simulation studies (issue 11): `reproduce` compares it with O1–O5 (MedRUE) and O1 with I_orient and I (arms), paired."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.arm_study import ArmMonteCarloContext, ArmStudySettings, analyse, arm_monte_carlo_robot, streams
from wrenchcal.cli import main
from wrenchcal.design import select_configurations
from wrenchcal.plan import task_weight
from wrenchcal.robots import get_robot
from wrenchcal.robots.medrue import MedRUE
from wrenchcal.simulate import NoiseModel, actual_parameters
from wrenchcal.study import MonteCarloContext, StudySettings, analyse_pool, make_pools, monte_carlo_robot, predicted_target_error, run_study

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def medrue_selections(medrue: MedRUE):
    """A 1,500-configuration pool, its Ω_t, and 30-configuration O1 and I selections."""
    whole, target = make_pools(medrue, 1500, np.random.default_rng(1))
    _, blocks = analyse_pool(medrue, whole)
    weight = task_weight(medrue, "I", target.q, blocks)
    chosen = {
        name: np.asarray(select_configurations(blocks.blocks, 30, index=name, rng=np.random.default_rng(0), target=weight if name == "I" else None).indices, dtype=np.intp)
        for name in ("O1", "I")
    }
    return whole, target, blocks, chosen


def test_the_i_selection_predicts_a_lower_target_error_than_o1(medrue: MedRUE, medrue_selections) -> None:
    whole, target, blocks, chosen = medrue_selections
    noise = NoiseModel()
    predicted = {name: predicted_target_error(medrue, whole.q[rows], target.q, blocks.free, noise, weighted=False) for name, rows in chosen.items()}
    for key in ("crb", "estimator"):
        assert 0 < predicted["I"][key] < predicted["O1"][key]
    assert predicted["O1"]["crb"] <= predicted["O1"]["estimator"] * (1 + 1e-9)  # the Cramér–Rao bound is the lower one
    # the prediction is first order in the noise: half the noise bounds, half the error
    half = predicted_target_error(medrue, whole.q[chosen["I"]], target.q, blocks.free, noise.scaled(0.5), weighted=False)
    assert half["crb"] == pytest.approx(predicted["I"]["crb"] / 2, rel=1e-9)


def _context(medrue: MedRUE, medrue_selections, chosen: dict[str, np.ndarray]) -> tuple[MonteCarloContext, tuple[np.ndarray, np.ndarray]]:
    whole, target, blocks, _ = medrue_selections
    settings = replace(StudySettings(pool_size=1500, n_calibration=30, indices=tuple(chosen), monte_carlo=1), noise=NoiseModel(samples=5))
    rng = np.random.default_rng(5)
    p_k = actual_parameters(medrue.params.nominal, medrue.params.kinds, blocks.free, settings.errors, rng)
    return MonteCarloContext(medrue, whole, target, chosen, blocks.free, settings), (p_k, rng.standard_normal((30, 5, 6)))


def test_every_index_calibrates_the_same_robot_with_the_same_noise(medrue: MedRUE, medrue_selections) -> None:
    """Paired: an index given O1's own configurations reproduces O1's calibration exactly (same robot, same noise pattern)."""
    chosen = medrue_selections[3]
    context, draw = _context(medrue, medrue_selections, {"O1": chosen["O1"], "I": chosen["O1"]})
    _, runs = monte_carlo_robot(context, draw)
    assert runs["I"] == runs["O1"]
    assert runs["O1"].target_rms_mm > 0


def test_per_robot_differences_are_deterministic_and_vanish_without_noise(medrue: MedRUE, medrue_selections) -> None:
    chosen = medrue_selections[3]
    context, (p_k, unit) = _context(medrue, medrue_selections, chosen)
    first, second = monte_carlo_robot(context, (p_k, unit))[1], monte_carlo_robot(context, (p_k, unit.copy()))[1]
    assert first == second
    assert first["I"].target_rms_mm != first["O1"].target_rms_mm  # different configurations, different errors
    noise_free = monte_carlo_robot(context, (p_k, np.zeros_like(unit)))[1]
    for run in noise_free.values():
        assert run.converged and run.target_rms_mm < 1e-6  # both recover the robot: a difference of 0


@pytest.mark.slow  # a small study end to end and its report: about 15 s
def test_a_small_study_writes_the_task_index_keys_and_they_validate(medrue: MedRUE, tmp_path: Path) -> None:
    from wrenchcal.report.study_report import write_study

    settings = StudySettings(pool_size=1500, n_calibration=30, noise_levels=(1.0,), monte_carlo=3, quick=True)
    _, target = make_pools(medrue, 1500, np.random.default_rng(9))
    study = run_study(medrue, settings, task_target_q=target.q[:100], task_target_source="t.csv")  # as reproduce --target t.csv
    results = write_study(study, tmp_path)
    jsonschema.Draft202012Validator(json.loads((DOCS / "results_schema.json").read_text())).validate(results)
    task = results["task_index"]
    assert (task["target_source"], task["target_configurations"], results["settings"]["target_size"]) == ("t.csv", 100, len(study.target))
    sel = results["selection"]
    assert task["predicted_target_rms_crb_mm"] == {"O1": sel["O1"]["predicted_target_rms_crb_mm"], "I": sel["I"]["predicted_target_rms_crb_mm"]}
    assert task["predicted_ratio_crb"] == pytest.approx(sel["O1"]["predicted_target_rms_crb_mm"] / sel["I"]["predicted_target_rms_crb_mm"], rel=1e-12)
    indices = results["monte_carlo_by_index"]["indices"]
    differences = np.subtract(indices["O1"]["target_rms_mm"], indices["I"]["target_rms_mm"])
    assert indices["O1"]["target_rms_minus_I_mm"] == pytest.approx(differences, abs=1e-12)
    assert task["paired_difference_mm"]["mean"] == pytest.approx(differences.mean(), rel=1e-12)
    assert task["robots_better_with_I"] == int(np.sum(differences > 0))
    test = task["paired_t_test"]
    assert (test["group_a"], test["group_b"]) == ("O1", "I")
    assert task["planned_comparison_significant"] == (test["pvalue"] < task["planned_comparison_alpha"])
    # Table 5 stays the paper's five indices; Table 4 and the chosen files include I
    assert set(results["table5"]["normality_whole_first_2000"]) == {"O1", "O2", "O3", "O4", "O5"}
    assert "I" in results["table4"]["target"]
    assert (tmp_path / results["files"]["chosen"]["I"]).is_file()
    assert "The task index I" in (tmp_path / "report.md").read_text()


def test_study_settings_refuse_i_orient_and_repeated_indices() -> None:
    with pytest.raises(ValueError, match="unknown observability index: I_orient"):
        StudySettings(indices=("O1", "I_orient"))
    with pytest.raises(ValueError, match="repeat"):
        StudySettings(indices=("O1", "I", "I"))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--index", "O7"], "'O7' is not one of 'I', 'I_orient'"),
        (["--index", "I_orient"], "--index I_orient is for serial arms"),
        (["--robot", "ur5e", "--index", "O1"], "'O1' is not one of"),
    ],
)
def test_bad_index_exits_2_with_one_line(tmp_path: Path, args: list[str], words: str) -> None:
    result = CliRunner().invoke(main, ["reproduce", "--quick", "--out", str(tmp_path / "out"), *args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wrenchcal: error:") and words in lines[0], result.output
    assert not (tmp_path / "out").exists()


def test_bad_target_file_exits_2_before_the_study(tmp_path: Path) -> None:
    target = tmp_path / "t.csv"
    target.write_text("q1_mm,q2_deg\n1,2\n")
    result = CliRunner().invoke(main, ["reproduce", "--quick", "--target", str(target), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wrenchcal: error:"), result.output


# -- the arm study ---------------------------------------------------------------------------
def test_arm_settings_refuse_an_unknown_task_index() -> None:
    with pytest.raises(ValueError, match="task_indices"):
        ArmStudySettings(task_indices=("O1",))
    with pytest.raises(ValueError, match="task_indices"):
        ArmStudySettings(task_indices=("I", "I"))


@pytest.mark.slow  # two arm Monte Carlo robots calibrated: about 3 s (the MedRUE's pairing is in the default run)
def test_arm_task_index_recordings_are_paired_with_o1() -> None:
    """An arm task index given O1's poses is O1's calibration exactly; given its own poses, another result of the same robot."""
    robot = get_robot("ur5e")
    whole, target = make_pools(robot, 1500, np.random.default_rng(3))
    analysis = analyse(robot, whole)
    settings = ArmStudySettings(pool_size=1500, n_poses=30, robots=1, samples=3)
    o1 = np.asarray(select_configurations(analysis.blocks.blocks, 30, index="O1", rng=np.random.default_rng(4)).indices)
    weight = task_weight(robot, "I_orient", target.q, analysis.blocks)
    i_orient = np.asarray(select_configurations(analysis.blocks.blocks, 30, index="I_orient", target=weight).indices)
    seeds = streams(2)
    draw = (seeds["robots"].spawn(1)[0], seeds["recordings"].spawn(1)[0])
    context = ArmMonteCarloContext(robot, target, whole.q[o1], analysis.free, settings, {"I": whole.q[o1], "I_orient": whole.q[i_orient]})
    result, runs = arm_monte_carlo_robot(context, draw)
    assert runs["I"] == runs["O1"]
    assert runs["O1"].orientation == pytest.approx(float(np.sqrt(np.mean(result.after.orientation**2))), rel=1e-12)
    assert runs["I_orient"] != runs["O1"]
    assert all(run.converged for run in runs.values())

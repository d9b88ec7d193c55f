"""The arm study (`wrenchcal reproduce --robot ur5e`): stages, CLI end to end, determinism, refusals."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.arm_study import (
    ArmStudySettings,
    analyse,
    calibrate_robot,
    draw_robot,
    floor_parameters,
    pose_errors,
    rotation_angle,
    swing_angle,
    tool_angular_jacobian,
)
from wrenchcal.cli import main
from wrenchcal.design import select_configurations
from wrenchcal.robots import get_robot
from wrenchcal.rotations import euler_xyz
from wrenchcal.study import make_pools

TOP_KEYS = {
    "format", "wrenchcal_version", "robot", "robot_source", "seed", "command", "settings", "files", "workspace",
    "identifiability", "selection", "monte_carlo", "sensor_matrix", "independent_study",
}


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


# -- swing–twist ------------------------------------------------------------------------------
@pytest.mark.parametrize("up", [np.array([0.0, 0.0, 1.0]), np.array([0.3, -0.2, 0.9])])
def test_heading_removal_is_exact_on_a_rotation_about_the_vertical(up: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    actual = np.stack([_axis_angle(rng.standard_normal(3), rng.uniform(0, 3)) for _ in range(20)])
    twist = _axis_angle(up, 0.37)
    model = twist @ actual  # the whole arm turned about the vertical (heading)
    errs = pose_errors(model, np.zeros((20, 3)), actual, np.zeros((20, 3)), up)
    np.testing.assert_allclose(errs.orientation, 0.37, atol=1e-12)
    np.testing.assert_allclose(errs.orientation_no_heading, 0.0, atol=1e-12)


def test_swing_angle_keeps_the_rotation_perpendicular_to_the_axis() -> None:
    rotation = np.stack([euler_xyz(0.5, 0.0, 0.2), euler_xyz(-1.1, 0.0, -0.05)])  # Rx(γ) Rz(α): swing about x, twist about z
    np.testing.assert_allclose(swing_angle(rotation, np.array([0.0, 0.0, 1.0])), [0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose(rotation_angle(_axis_angle([1, 2, 3], 1e-7)[None]), [1e-7], rtol=1e-8)


# -- stages --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ur5e_setup():
    robot = get_robot("ur5e")
    whole, target = make_pools(robot, 1500, np.random.default_rng(3))
    analysis = analyse(robot, whole)
    chosen = select_configurations(analysis.blocks.blocks, 40, index="O1", rng=np.random.default_rng(4)).indices
    return robot, whole, target, analysis, whole.q[np.asarray(chosen)]


def test_ranks_agree_with_the_independent_study(ur5e_setup) -> None:
    robot, _, _, analysis, _ = ur5e_setup
    assert (analysis.identifiability.rank, len(analysis.names)) == (24, 45)
    assert set(analysis.reasons) == set(analysis.identifiability.eliminated_names)
    assert "heading" in analysis.reasons["dtheta1"] and "translation" in analysis.reasons["dd2"]


def test_noise_free_recovery_of_the_identifiable_parameters(ur5e_setup) -> None:
    robot, _, _, analysis, q_cal = ur5e_setup
    free = analysis.free
    n_params = len(robot.params)
    p, bias = draw_robot(robot, ArmStudySettings().tolerances, np.random.default_rng(8))
    kept = np.zeros(n_params, dtype=bool)
    kept[free[free < n_params]] = True
    p = np.where(kept, p, robot.params.nominal)  # errors on the identifiable parameters only: the truth is reachable
    settings = ArmStudySettings(sigma_force=1e-11, sigma_torque=1e-12, samples=3)
    cal = calibrate_robot(robot, q_cal, free, p, bias, settings.recording_model(), np.random.default_rng(9))
    x_true = np.concatenate([p, bias])
    x_cal = np.concatenate([cal.outcome.p, cal.outcome.bias])
    assert np.max(np.abs(x_cal - x_true)[free]) < 1e-9
    np.testing.assert_allclose(floor_parameters(robot, q_cal, free, p), p, atol=1e-12)


def test_floor_model_reproduces_every_wrench_and_loses_only_heading(ur5e_setup) -> None:
    robot, _, target, analysis, q_cal = ur5e_setup
    p, _ = draw_robot(robot, ArmStudySettings().tolerances, np.random.default_rng(12))
    floor = floor_parameters(robot, q_cal, analysis.free, p)
    np.testing.assert_allclose(robot.forward(target.q, floor).wrench, robot.forward(target.q, p).wrench, atol=1e-11)
    actual, model = robot.forward(target.q, p), robot.forward(target.q, floor)
    up = -robot.core.frames(p).gravity_base
    errs = pose_errors(model.rotation, model.position, actual.rotation, actual.position, up)
    assert np.max(errs.orientation_no_heading) < 1e-8 < np.max(errs.orientation)


def test_tool_angular_jacobian_matches_finite_differences(ur5e_setup) -> None:
    robot, whole, _, _, _ = ur5e_setup
    q = whole.q[:7]
    p = draw_robot(robot, ArmStudySettings().tolerances, np.random.default_rng(2))[0]
    jac = tool_angular_jacobian(robot, q, p)
    h = 1e-6
    for k in range(len(robot.params)):
        dp = np.zeros(len(robot.params))
        dp[k] = h
        d_rot = (robot.forward(q, p + dp).rotation - robot.forward(q, p - dp).rotation) / (2 * h)
        m = d_rot @ np.swapaxes(robot.forward(q, p).rotation, 1, 2)
        omega = 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1)
        np.testing.assert_allclose(jac[:, :, k], omega, atol=1e-7, err_msg=robot.params.names[k])


# -- the command -----------------------------------------------------------------------------------
def _read_csv(path: Path) -> dict[str, list[str]]:
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    rows = list(csv.DictReader(lines))
    return {key: [row[key] for row in rows] for key in rows[0]}


def _run(args: list[str]):
    return CliRunner().invoke(main, args)


SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "arm_study_schema.json"


def _check_outputs(out: Path) -> dict:
    results = json.loads((out / "results.json").read_text())
    assert results["format"] == "wrenchcal-arm-study/1"
    jsonschema.validate(results, json.loads(SCHEMA.read_text()))
    assert TOP_KEYS <= set(results)
    for name in [v for v in results["files"].values() if isinstance(v, str)] + list(results["files"]["figures"].values()):
        assert (out / name).is_file(), name
    assert results["identifiability"]["rank_text"] == "24 of 45" and results["identifiability"]["independent_study"]["agrees"]
    robots = _read_csv(out / "robots.csv")
    mc = results["monte_carlo"]
    assert len(robots["robot"]) == mc["robots"]
    # the report's numbers are recomputable from the per-robot CSV
    after = np.array(robots["orientation_after_rms_deg"], dtype=float)
    assert mc["orientation_deg"]["after"]["mean"] == pytest.approx(after.mean(), rel=1e-12)
    position_worse = np.array([v == "true" for v in robots["position_worse"]])
    assert mc["share_worse"]["position"] == pytest.approx(position_worse.mean())
    # the floor is what calibration cannot remove: below the error after, on average
    floor = np.array(robots["position_floor_rms_mm"], dtype=float)
    assert floor.mean() <= np.array(robots["position_after_rms_mm"], dtype=float).mean()
    assert np.array(robots["orientation_floor_rms_deg"], dtype=float).mean() <= after.mean()
    assert "wrenchcal reproduce --robot ur5e" in (out / "report.md").read_text()
    return results


@pytest.mark.slow
def test_reproduce_ur5e_small_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "arm"
    args = ["--robot", "ur5e", "--quick", "--monte-carlo", "1", "--poses", "30", "--samples", "5", "--pool-size", "600"]
    result = _run(["reproduce", *args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    results = _check_outputs(out)
    assert results["command"] == "wrenchcal reproduce --robot ur5e --quick --seed 0 --monte-carlo 1 --samples 5 --poses 30 --pool-size 600"


@pytest.mark.slow  # two quick studies: about half a minute
def test_reproduce_ur5e_quick_is_byte_identical_on_rerun(tmp_path: Path) -> None:
    outs = []
    for name in ("first", "second"):
        out = tmp_path / name
        result = _run(["reproduce", "--robot", "ur5e", "--quick", "--seed", "3", "--out", str(out)])
        assert result.exit_code == 0, result.output
        outs.append(out)
    results = _check_outputs(outs[0])
    assert results["seed"] == 3 and results["settings"]["robots"] == 5
    names = sorted(p.name for p in outs[0].iterdir())
    assert names == sorted(p.name for p in outs[1].iterdir())
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name


@pytest.mark.slow
def test_reproduce_panda_quick(tmp_path: Path) -> None:
    out = tmp_path / "panda"
    result = _run(["reproduce", "--robot", "panda", "--quick", "--monte-carlo", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    results = json.loads((out / "results.json").read_text())
    assert results["identifiability"]["rank_text"] == "26 of 47" and results["identifiability"]["independent_study"]["agrees"]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--robot", "ur5e", "--weighted"], "--weighted"),
        (["--robot", "ur5e", "--method", "scipy", "--errors-on", "all"], "--method, --errors-on"),
        (["--robot", "ur5e", "--bound-sigmas", "2"], "--bound-sigmas"),
        (["--poses", "30"], "--poses"),
        (["--robot", "medrue", "--poses", "30", "--pool-size", "100"], "--poses, --pool-size"),
        (["--robot", "ur5e", "--monte-carlo", "0"], "at least 1 robot"),
        (["--robot", "ur5e", "--poses", "5000", "--quick"], "pool_size"),
        (["--robot", "no-such-robot"], "unknown robot"),
    ],
)
def test_options_of_the_other_study_are_refused(tmp_path: Path, args: list[str], words: str) -> None:
    out = tmp_path / "report"
    result = _run(["reproduce", "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal:")]
    assert len(lines) == 1 and words in lines[0], result.output
    assert not out.exists()

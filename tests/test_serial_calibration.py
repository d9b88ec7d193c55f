"""Calibrating a serial arm: noise-free recovery, the payload fit, and the CLI loop on a UR5e."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.calibrate import BIAS_NAMES, CalibrateSettings, PreparedData, calibrate, select_parameters
from wrenchcal.cli import main
from wrenchcal.robots import get_robot


@pytest.fixture(scope="module")
def ur5e():
    return get_robot("ur5e")


def _noise_free_data(robot, q: np.ndarray, p: np.ndarray, bias: np.ndarray) -> PreparedData:
    wrench = robot.forward(q, p).wrench + bias
    n = len(q)
    sigma = np.broadcast_to([0.05, 0.05, 0.05, 0.0025, 0.0025, 0.0025], (n, 6)).copy()
    return PreparedData(tuple(f"c{k}" for k in range(n)), q, wrench, sigma, sigma[0].copy(), np.full(n, 30), np.zeros(n, dtype=int))


def test_noise_free_full_fit_recovers_every_identifiable_parameter(ur5e) -> None:
    selection = select_parameters(ur5e, CalibrateSettings(reference_pool=600), "all")
    assert len(selection.free) == 24  # of 45: an independent study found the same rank
    rng = np.random.default_rng(3)
    q = ur5e.workspace.pools(ur5e, 60, rng)[0].q
    truth = ur5e.params.nominal.copy()
    kinematic = selection.free[selection.free < len(truth)]
    for k in kinematic:
        truth[k] += {"angle": np.deg2rad(0.2), "length": 2e-3, "mass": 0.05}[ur5e.params.kinds[k]] * rng.uniform(-1, 1)
    bias = rng.uniform(-1, 1, 6) * [2, 2, 2, 0.1, 0.1, 0.1]
    outcome = calibrate(ur5e, _noise_free_data(ur5e, q, truth, bias), free=selection.free)
    np.testing.assert_allclose(outcome.p[kinematic], truth[kinematic], rtol=0, atol=1e-9)
    np.testing.assert_allclose(outcome.bias, bias, atol=1e-9)


def test_payload_fit_keeps_the_kinematics_and_names_why(ur5e) -> None:
    selection = select_parameters(ur5e, CalibrateSettings(reference_pool=400), "payload")
    names = ur5e.params.names + BIAS_NAMES
    assert {names[k] for k in selection.free} == {"m", "xG", "yG", "zG", "beta0", "gamma0", *BIAS_NAMES}
    assert selection.fixed["alpha0"].startswith("a rotation about the vertical")
    assert selection.fixed["dtheta2"].startswith("fixed by --fit payload")
    # six poses, exact kinematics, a different tool: mass, CoG, tilt and bias recovered exactly
    q = ur5e.workspace.pools(ur5e, 6, np.random.default_rng(4))[0].q
    truth = ur5e.params.nominal.copy()
    idx = ur5e.params.index
    truth[idx["m"]] = 1.37
    truth[[idx["xG"], idx["yG"], idx["zG"]]] += [0.004, -0.006, 0.03]
    truth[idx["beta0"]] += np.deg2rad(0.3)
    bias = np.array([1.5, -0.7, 2.0, 0.05, -0.02, 0.01])
    outcome = calibrate(ur5e, _noise_free_data(ur5e, q, truth, bias), free=selection.free)
    np.testing.assert_allclose(outcome.p, truth, atol=1e-9)
    np.testing.assert_allclose(outcome.bias, bias, atol=1e-9)


@pytest.mark.slow
def test_cli_loop_on_a_ur5e(tmp_path) -> None:
    runner = CliRunner()

    def run(*args: str) -> None:
        result = runner.invoke(main, list(args), catch_exceptions=False)
        assert result.exit_code == 0, result.output

    d = tmp_path
    run("plan", "--robot", "ur5e", "--n", "40", "--pool-size", "1500", "--seed", "1", "--out", str(d / "plan.csv"))
    run("simulate-recording", "--robot", "ur5e", "--plan", str(d / "plan.csv"), "--out", str(d / "rec.csv"), "--truth-out", str(d / "truth.json"), "--samples", "20", "--seed", "2")
    run("simulate-recording", "--robot", "ur5e", "--plan", str(d / "plan.csv"), "--out", str(d / "hold.csv"), "--actual", str(d / "truth.json"), "--samples", "20", "--seed", "3")
    run("calibrate", "--robot", "ur5e", "--data", str(d / "rec.csv"), "--out", str(d / "cal.json"))
    run("validate", "--robot", "ur5e", "--params", str(d / "cal.json"), "--data", str(d / "hold.csv"), "--json", str(d / "val.json"))
    cal, truth = json.loads((d / "cal.json").read_text()), json.loads((d / "truth.json").read_text())
    low, high = cal["intervals_95"]["m_kg"]
    assert low <= truth["parameters"]["m_kg"] <= high or abs(cal["parameters"]["m_kg"] - truth["parameters"]["m_kg"]) < 1e-3
    assert cal["calibration"]["fit"] == "all" and "dd1_mm" in cal["calibration"]["not_identified"]
    val = json.loads((d / "val.json").read_text())
    assert val["torque_Nm"]["after"]["mean"] < 0.2 * val["torque_Nm"]["before"]["mean"]
    run("forward", "--robot", "ur5e", "--joints", str(d / "plan.csv"), "--params", str(d / "cal.json"), "--out", str(d / "fwd.csv"))


def test_plan_for_a_payload_fit_needs_only_a_handful_of_poses(tmp_path) -> None:
    runner = CliRunner()
    args = ["plan", "--robot", "ur5e", "--n", "3", "--pool-size", "600", "--seed", "2"]
    full = runner.invoke(main, args + ["--out", str(tmp_path / "all.csv")])
    assert full.exit_code == 2 and "too small: 24 parameters" in full.output and not (tmp_path / "all.csv").exists()
    payload = runner.invoke(main, args + ["--fit", "payload", "--out", str(tmp_path / "payload.csv")])
    assert payload.exit_code == 0, payload.output
    rows = [line for line in (tmp_path / "payload.csv").read_text().splitlines() if not line.startswith("#")]
    assert rows[0].startswith("config_id,q1_deg") and len(rows) == 4

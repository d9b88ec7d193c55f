"""Trust (issue 10): priors and the MAP fit, the verdict's statistics, plausibility checks, tolerances in robot files."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.calibrate import CalibrateSettings, PreparedData, _posterior_covariance, calibrate, select_parameters
from wrenchcal.cli import main
from wrenchcal.plausibility import Finding, check_lever_before_fit, check_mass_before_fit, check_samples
from wrenchcal.priors import Tolerances
from wrenchcal.robots import get_robot
from wrenchcal.robots.robotfile import load_robot_file
from wrenchcal.simulate import tolerance_parameters
from wrenchcal.verdict import judge, predict_quantity

ROBOTS = Path(__file__).resolve().parents[1] / "src" / "wrenchcal" / "robots"


@pytest.fixture(scope="module")
def ur5e():
    return get_robot("ur5e")


@pytest.fixture(scope="module")
def ur5e_selection(ur5e):
    return select_parameters(ur5e, CalibrateSettings(reference_pool=600), "all", explain=False)


def _data(robot, q, p, bias, sigma, rng=None) -> PreparedData:
    wrench = robot.forward(q, p).wrench + bias
    if rng is not None:
        wrench = wrench + rng.standard_normal(wrench.shape) * sigma
    n = len(q)
    s = np.broadcast_to(sigma, (n, 6)).copy()
    return PreparedData(tuple(f"c{k}" for k in range(n)), q, wrench, s, s[0].copy(), np.ones(n, dtype=int), np.zeros(n, dtype=int))


def test_map_with_a_vanishing_prior_is_the_plain_fit(ur5e, ur5e_selection) -> None:
    """σ_prior → ∞: the MAP estimate of the identifiable entries tends to the least-squares one."""
    rng = np.random.default_rng(5)
    q = ur5e.workspace.pools(ur5e, 40, rng)[0].q
    truth = tolerance_parameters(ur5e, 2e-3, 0.01, rng)
    sigma = np.array([0.05, 0.05, 0.05, 0.0025, 0.0025, 0.0025])
    data = _data(ur5e, q, truth, np.zeros(6), sigma, rng)
    free = ur5e_selection.free
    plain = calibrate(ur5e, data, free=free)
    wide = np.full(len(ur5e.params) + 6, 1e4)
    # fitting only the identifiable entries: the wide prior must not move them
    vague = calibrate(ur5e, data, free=free, prior_sigma=wide, fitted=free)
    x_plain = np.concatenate([plain.p, plain.bias])[free]
    x_vague = np.concatenate([vague.p, vague.bias])[free]
    np.testing.assert_allclose(x_vague, x_plain, rtol=0, atol=1e-7 * (1 + np.abs(x_plain)).max())
    assert vague.effective_parameters == pytest.approx(len(free), abs=1e-3)


def test_map_fits_every_parameter_and_leaves_invisible_ones_at_the_drawing(ur5e, ur5e_selection) -> None:
    rng = np.random.default_rng(6)
    q = ur5e.workspace.pools(ur5e, 40, rng)[0].q
    truth = tolerance_parameters(ur5e, 2e-3, 0.01, rng)
    sigma = np.array([0.05, 0.05, 0.05, 0.0025, 0.0025, 0.0025])
    data = _data(ur5e, q, truth, np.zeros(6), sigma, rng)
    n_all = len(ur5e.params) + 6
    prior = ur5e.tolerances.sigma(ur5e.params)
    out = calibrate(ur5e, data, free=ur5e_selection.free, prior_sigma=prior, fitted=np.arange(n_all))
    assert len(out.free) == n_all
    # a link length the wrench cannot see: no data column, so the MAP keeps the drawing and the prior's σ
    k = ur5e.params.index["dd1"]
    assert out.p[k] == pytest.approx(ur5e.params.nominal[k], abs=1e-12)
    assert out.standard_errors[k] == pytest.approx(prior[k], rel=1e-6)
    # the mounting tilt, which the wrench sees directly: the data shrink its σ far below the prior's
    j = ur5e.params.index["beta0"]
    assert out.standard_errors[j] < 0.1 * prior[j]
    assert 0 < out.effective_parameters < len(ur5e_selection.free) + 1


def test_posterior_covariance_is_the_inverse_of_data_plus_prior_information() -> None:
    rng = np.random.default_rng(1)
    jac = rng.standard_normal((50, 4)) * [1.0, 1e-3, 10.0, 0.0]  # one column the data cannot see
    prior = np.array([0.5, 2.0, 0.1, 3.0])
    chi2 = 50.0 - 3.0  # s² = 1 for k_eff = 3
    cov, k_eff = _posterior_covariance(jac, chi2, prior)
    a = jac.T @ jac
    h = np.diag(prior**-2.0) + a / (chi2 / (50 - k_eff))
    np.testing.assert_allclose(cov, np.linalg.inv(h), rtol=1e-10, atol=1e-14)
    assert k_eff == pytest.approx(np.trace(a @ np.linalg.inv(a + np.diag(prior**-2.0))), rel=1e-10)
    assert cov[3, 3] == pytest.approx(prior[3] ** 2)


def test_predicted_gain_matches_monte_carlo_over_the_posterior() -> None:
    """Δ = E(p₀) − E(p̂) is linear in p_true: its mean and σ are exact; sampling the posterior agrees."""
    rng = np.random.default_rng(2)
    p = 5
    jac = rng.standard_normal((200, 3, p))
    m = np.einsum("nip,niq->pq", jac, jac) / 200
    root = rng.standard_normal((p, p)) * 0.1
    cov = root @ root.T + 0.01 * np.eye(p)
    mean = rng.standard_normal(p) * 0.2
    drawing = np.zeros(p)
    estimate = mean + rng.standard_normal(p) * 0.05  # a plain estimate, not the posterior mean
    q = predict_quantity("position", "mm", 1.0, m, drawing, estimate, mean, cov, np.eye(p))
    truth = rng.multivariate_normal(mean, cov, size=200_000)
    e0 = np.einsum("np,pq,nq->n", drawing - truth, m, drawing - truth)
    e1 = np.einsum("np,pq,nq->n", estimate - truth, m, estimate - truth)
    gain = e0 - e1
    assert q.gain_mean == pytest.approx(gain.mean(), abs=4 * gain.std() / math.sqrt(len(gain)))
    assert q.gain_sd == pytest.approx(gain.std(), rel=0.01)
    assert q.probability_improved == pytest.approx(np.mean(gain > 0), abs=0.01)
    assert q.calibrated_rms == pytest.approx(math.sqrt(e1.mean()), rel=0.01)
    assert q.drawing_rms == pytest.approx(math.sqrt(e0.mean()), rel=0.01)


def _quantity(probability: float):
    status = "improves" if probability >= 0.99 else ("not_better" if probability < 0.5 else "inconclusive")
    from wrenchcal.verdict import QuantityPrediction

    return QuantityPrediction("position", "mm", 2.0, 1.0, 2.0, 3.0, 1.0, probability, status)


def test_judge_orders_inconsistent_not_better_improves_inconclusive() -> None:
    bad = Finding("mass", "Fx_N", "the forces imply a 0.3 g tool", "inconsistent", 1e-3)
    note = Finding("mass", "Fx_N", "a note", "note", 2.5)
    assert judge([_quantity(0.999)], [bad]).verdict == "inconsistent"
    assert judge([_quantity(0.999)], [note]).verdict == "improves"
    assert judge([_quantity(0.999), _quantity(0.3)], []).verdict == "not_better"
    assert judge([_quantity(0.999), _quantity(0.8)], []).verdict == "inconclusive"
    verdict = judge([_quantity(0.8)], [])
    assert verdict.verdict == "inconclusive" and not verdict.fails and "\n" not in verdict.reason
    assert judge([_quantity(0.3)], []).fails


def test_sample_checks_name_frozen_and_dead_channels() -> None:
    ids = tuple(f"c{k}" for k in range(8))
    wrench = np.random.default_rng(0).standard_normal((8, 6))
    frozen = np.zeros((8, 6), dtype=bool)
    frozen[2, 2] = True
    (note,) = check_samples(ids, frozen, wrench)
    assert note.severity == "note" and note.columns == "Fz_N" and "c2" in note.message
    frozen[:, :] = True
    (sensor,) = check_samples(ids, frozen, wrench)
    assert sensor.check == "frozen_sensor" and sensor.severity == "inconsistent"
    wrench[:, 5] = 0.25
    dead = check_samples(ids, None, wrench)
    assert [f.columns for f in dead] == ["Tz_Nm"]


def test_mass_and_lever_checks_name_the_unit_factor(ur5e) -> None:
    rng = np.random.default_rng(4)
    q = ur5e.workspace.pools(ur5e, 20, rng)[0].q
    wrench = ur5e.forward(q).wrench
    m = ur5e.params.nominal[ur5e.params.index["m"]]
    assert check_mass_before_fit(wrench, m) == ([], None)
    (kn,), _ = check_mass_before_fit(wrench / 1000, m)
    assert kn.severity == "inconsistent" and "1000" in kn.message and kn.columns.startswith("Fx_N")
    (heavy,), start = check_mass_before_fit(wrench * 10, m)
    assert heavy.severity == "note" and start == pytest.approx(10 * m, rel=0.01)
    cog = np.array([0.0, 0.0, 0.06])
    assert check_lever_before_fit(wrench, cog, 0.5) == []
    nmm = wrench.copy()
    nmm[:, 3:] *= 1000
    (far,) = check_lever_before_fit(nmm, cog, 0.5)
    assert far.columns.startswith("Tx_Nm") and "1000" in far.message


def test_tolerances_from_a_robot_file(tmp_path: Path) -> None:
    text = (ROBOTS / "ur5e.toml").read_text()
    path = tmp_path / "arm.toml"
    path.write_text(text + "\n[tolerances]\nlength_mm = 0.2\nangle_deg = 0.05\n[tolerances.parameters]\ndtheta2_deg = 0.01\n")
    robot = load_robot_file(path)
    sigma = robot.tolerances.sigma(robot.params)
    index = robot.params.index
    assert sigma[index["dd1"]] == pytest.approx(0.2e-3)
    assert sigma[index["dalpha2"]] == pytest.approx(math.radians(0.05))
    assert sigma[index["dtheta2"]] == pytest.approx(math.radians(0.01))
    assert sigma[index["alpha0"]] == pytest.approx(math.radians(1.0))  # the mounting's default
    assert sigma[index["m"]] >= 1.0


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ("[tolerances]\nlength_mm = -1\n", "[tolerances] length_mm"),
        ("[tolerances]\nwidth_mm = 1\n", "unknown key"),
        ("[tolerances.parameters]\nnope_deg = 0.1\n", "nope_deg"),
        ("[tolerances.parameters]\ndtheta2_deg = 0\n", "dtheta2_deg"),
    ],
)
def test_bad_tolerances_are_one_line_errors(tmp_path: Path, extra: str, needle: str) -> None:
    path = tmp_path / "arm.toml"
    path.write_text((ROBOTS / "ur5e.toml").read_text() + "\n" + extra)
    result = CliRunner().invoke(main, ["identifiability", "--robot", str(path), "--pool-size", "50"])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error")]
    assert len(lines) == 1 and needle in lines[0]
    assert lines[0].count("arm.toml") == 1, lines[0]  # the file is named once


def test_tolerance_draws_have_the_tolerance_as_sigma(ur5e) -> None:
    rng = np.random.default_rng(9)
    draws = np.array([tolerance_parameters(ur5e, 2e-3, 0.01, rng) for _ in range(3000)]) - ur5e.params.nominal
    sigma = ur5e.tolerances.sigma(ur5e.params)[: len(ur5e.params)]
    k = ur5e.params.index["da2"]
    assert draws[:, k].std() == pytest.approx(sigma[k], rel=0.06)
    assert np.all(np.abs(draws[:, ur5e.params.index["m"]]) <= 0.01)


def test_default_tolerances_are_positive() -> None:
    with pytest.raises(ValueError):
        Tolerances(length=0.0)
    assert Tolerances().as_dict()["angle_deg"] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def recording_dir(tmp_path_factory) -> Path:
    """A 20-pose simulated UR5e recording (5 samples per pose) and its plan."""
    folder = tmp_path_factory.mktemp("trust")
    runner = CliRunner()
    plan = folder / "plan.csv"
    assert runner.invoke(main, ["plan", "--robot", "ur5e", "--n", "20", "--pool-size", "600", "--seed", "1", "--out", str(plan)]).exit_code == 0
    result = runner.invoke(main, ["simulate-recording", "--robot", "ur5e", "--plan", str(plan), "--out", str(folder / "rec.csv"), "--samples", "5", "--seed", "2"])
    assert result.exit_code == 0, result.output
    return folder


def _rewrite(source: Path, target: Path, change) -> None:
    lines = source.read_text().splitlines()
    header_at = next(k for k, line in enumerate(lines) if not line.startswith("#"))
    header = lines[header_at].split(",")
    out = lines[: header_at + 1]
    seen: dict[str, list[str]] = {}
    for line in lines[header_at + 1 :]:
        row = line.split(",")
        change(dict(zip(header, range(len(header)))), row, seen)
        out.append(",".join(row))
    target.write_text("\n".join(out) + "\n")


def _scale(columns: tuple[str, ...], factor: float):
    def change(ix, row, seen) -> None:
        for c in columns:
            row[ix[c]] = repr(float(row[ix[c]]) * factor)

    return change


def _freeze(ix, row, seen) -> None:
    first = seen.setdefault(row[ix["config_id"]], list(row))
    for c in ("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"):
        row[ix[c]] = first[ix[c]]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "change", "exit_code", "verdict", "needle"),
    [
        ("frozen", _freeze, 4, "inconsistent", "do not vary"),
        ("nmm", _scale(("Tx_Nm", "Ty_Nm", "Tz_Nm"), 1000.0), 4, "inconsistent", "Tx_Nm"),
        ("kn", _scale(("Fx_N", "Fy_N", "Fz_N"), 1e-3), 4, "inconsistent", "Fx_N"),
        ("negated", _scale(("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"), -1.0), 4, "inconsistent", "opposite sign"),
    ],
)
def test_implausible_recordings_get_the_inconsistent_verdict(recording_dir: Path, tmp_path: Path, case, change, exit_code, verdict, needle) -> None:
    rec = tmp_path / f"{case}.csv"
    _rewrite(recording_dir / "rec.csv", rec, change)
    out = tmp_path / "cal.json"
    result = CliRunner().invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(rec), "--out", str(out)])
    assert result.exit_code == exit_code, result.output
    final = [line for line in result.output.splitlines() if line.startswith("wrenchcal: verdict:")]
    assert len(final) == 1 and needle in final[0]
    document = json.loads(out.read_text())  # written, marked
    assert document["calibration"]["verdict"] == verdict
    assert any(needle in f["message"] for f in document["calibration"]["plausibility"])


@pytest.mark.slow
def test_a_silent_sensor_fails_naming_the_dead_channels(recording_dir: Path, tmp_path: Path) -> None:
    rec = tmp_path / "silent.csv"
    _rewrite(recording_dir / "rec.csv", rec, _scale(("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"), 0.0))
    out = tmp_path / "cal.json"
    result = CliRunner().invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(rec), "--out", str(out)])
    assert result.exit_code == 3, result.output
    final = result.output.strip().splitlines()[-1]
    assert final.startswith("wrenchcal: calibration failed: the recording is inconsistent: Fx_N, Fy_N, Fz_N, Tx_Nm, Ty_Nm, Tz_Nm read(s) one value")
    assert not out.exists()


@pytest.mark.slow
def test_ten_times_the_mass_calibrates_from_the_measured_mass(recording_dir: Path, tmp_path: Path) -> None:
    rec = tmp_path / "heavy.csv"
    _rewrite(recording_dir / "rec.csv", rec, _scale(("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"), 10.0))
    out = tmp_path / "cal.json"
    result = CliRunner().invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(rec), "--out", str(out)])
    assert result.exit_code in (0, 4), result.output
    assert "fit starts from the measured mass" in result.output
    cal = json.loads(out.read_text())["calibration"]
    nominal = get_robot("ur5e").params.nominal[get_robot("ur5e").params.index["m"]]
    assert cal["tool"]["mass_kg"] == pytest.approx(10 * nominal, rel=0.05)


def test_verdict_keys_prior_and_strict(recording_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "cal.json"
    runner = CliRunner()
    result = runner.invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(recording_dir / "rec.csv"), "--out", str(out)])
    assert result.exit_code in (0, 4), result.output
    cal = json.loads(out.read_text())["calibration"]
    assert cal["verdict"] in ("improves", "inconclusive", "not_better", "inconsistent")
    assert cal["verdict_reason"] and "\n" not in cal["verdict_reason"]
    assert set(cal["verdict_details"]["quantities"]) == {"position", "orientation"}
    assert cal["prior"]["used"] is True
    prior = cal["prior"]["parameters"]
    assert prior["dd1_mm"]["posterior_sigma"] == pytest.approx(prior["dd1_mm"]["prior_sigma"], rel=1e-6)
    assert "dalpha1_deg" in cal["prior"]["informed_by_data"] and "dd1_mm" not in cal["prior"]["informed_by_data"]
    assert result.output.splitlines()[-1].startswith(("calibrated: " + cal["verdict"], "wrenchcal: verdict: " + cal["verdict"]))


@pytest.mark.slow
def test_no_prior_and_strict(recording_dir: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "cal.json"
    assert runner.invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(recording_dir / "rec.csv"), "--out", str(out)]).exit_code in (0, 4)
    cal = json.loads(out.read_text())["calibration"]
    plain = tmp_path / "plain.json"
    result = runner.invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(recording_dir / "rec.csv"), "--out", str(plain), "--no-prior"])
    assert result.exit_code in (0, 4), result.output
    cal_plain = json.loads(plain.read_text())["calibration"]
    assert cal_plain["prior"]["used"] is False
    assert json.loads(plain.read_text())["parameters"]["dtheta3_deg"] == pytest.approx(0.0, abs=1e-12)  # left at the drawing without a prior
    if cal["verdict"] == "inconclusive":
        strict = runner.invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(recording_dir / "rec.csv"), "--out", str(tmp_path / "s.json"), "--strict"])
        assert strict.exit_code == 4 and "wrenchcal: verdict: inconclusive" in strict.output


def _rows(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if line and not line.startswith("#")][1:]


@pytest.mark.slow
def test_plan_holdout_is_disjoint_and_validate_says_when_poses_coincide(recording_dir: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    plan = tmp_path / "plan.csv"
    result = runner.invoke(main, ["plan", "--robot", "ur5e", "--n", "20", "--pool-size", "600", "--seed", "1", "--holdout", "8", "--out", str(plan)])
    assert result.exit_code == 0, result.output
    held = tmp_path / "plan_holdout.csv"
    assert len(_rows(held)) == 8 and all(row.startswith("h") for row in _rows(held))
    ur5e = get_robot("ur5e")
    from wrenchcal.io import read_joints
    from wrenchcal.validate import coinciding_poses

    q_plan, _ = read_joints(plan, ur5e.joints.columns, ur5e.joints.to_si)
    q_held, _ = read_joints(held, ur5e.joints.columns, ur5e.joints.to_si)
    assert not np.any(coinciding_poses(ur5e, q_held, q_plan))
    cal = tmp_path / "cal.json"
    assert runner.invoke(main, ["calibrate", "--robot", "ur5e", "--data", str(recording_dir / "rec.csv"), "--out", str(cal)]).exit_code in (0, 4)
    truth = tmp_path / "truth.json"
    rec_held = tmp_path / "held.csv"
    same = tmp_path / "same.csv"
    assert runner.invoke(main, ["simulate-recording", "--robot", "ur5e", "--plan", str(recording_dir / "plan.csv"), "--out", str(same), "--truth-out", str(truth), "--samples", "5", "--seed", "2"]).exit_code == 0
    assert runner.invoke(main, ["simulate-recording", "--robot", "ur5e", "--plan", str(held), "--out", str(rec_held), "--actual", str(truth), "--samples", "5", "--seed", "3"]).exit_code == 0
    report = tmp_path / "v.json"
    warned = runner.invoke(main, ["validate", "--robot", "ur5e", "--params", str(cal), "--data", str(same), "--json", str(report)])
    assert warned.exit_code == 0 and "coincide with poses of the calibration" in warned.output
    assert json.loads(report.read_text())["holdout_overlap"]["coinciding"] == 20
    clean = runner.invoke(main, ["validate", "--robot", "ur5e", "--params", str(cal), "--data", str(rec_held), "--json", str(report)])
    assert clean.exit_code == 0 and "coincide" not in clean.output
    document = json.loads(report.read_text())
    assert document["holdout_overlap"]["coinciding"] == 0
    change = document["tcp_change"]
    assert change["position_mm"]["max"] >= change["position_mm"]["rms"] > 0 and "orientation_deg" in change


@pytest.mark.parametrize("text", ["abc", "-1", "0", "1.0inch", "nan"])
def test_target_accuracy_bad_values_are_one_line_errors(tmp_path: Path, text: str) -> None:
    result = CliRunner().invoke(main, ["plan", "--robot", "ur5e", "--pool-size", "300", "--target-accuracy", text, "--out", str(tmp_path / "p.csv")])
    assert result.exit_code == 2
    assert [line for line in result.output.splitlines() if line.startswith("wrenchcal:")] == [line for line in result.output.splitlines() if "--target-accuracy" in line and line.startswith("wrenchcal: error")]
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.slow
def test_target_accuracy_sizes_the_plan_or_says_what_stops_it(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "p.csv"
    unreachable = runner.invoke(main, ["plan", "--robot", "ur5e", "--pool-size", "400", "--seed", "1", "--target-accuracy", "0.01", "--out", str(out)])
    assert unreachable.exit_code == 4, unreachable.output
    (line,) = [line for line in unreachable.output.splitlines() if line.startswith("wrenchcal: verdict:")]
    assert "gravity alone cannot reach 0.01 mm" in line and "_mm" in line
    assert not out.exists()  # no plan, but the sizing table and figure that show why
    assert (tmp_path / "p_sizing.csv").read_text().count("\n") > 3 and (tmp_path / "p_sizing.png").stat().st_size > 0
    reachable = runner.invoke(main, ["plan", "--robot", "ur5e", "--pool-size", "400", "--seed", "1", "--target-accuracy", "0.5deg", "--out", str(out)])
    assert reachable.exit_code == 0, reachable.output
    (chosen,) = [line for line in reachable.output.splitlines() if line.startswith("target 0.5 deg")]
    n = int(chosen.split(":")[1].split("poses")[0])
    assert len(_rows(out)) == n
    assert chosen in out.read_text()  # the plan file says what it was sized for


@pytest.mark.slow
def test_sizing_predictions_fall_with_samples_and_stay_above_the_floor(ur5e, ur5e_selection) -> None:
    from wrenchcal.cache import recording_blocks
    from wrenchcal.sizing import size_recording

    rng = np.random.default_rng(0)
    pool = ur5e.workspace.pools(ur5e, 400, rng)
    free = ur5e_selection.free
    sizing = size_recording(ur5e, 1.0, "orientation", pool[0].q, pool[1].q[:200], free, recording_blocks(ur5e, pool[0].q, free), 0)
    by_n: dict[int, list[float]] = {}
    for row in sizing.rows:
        by_n.setdefault(row.n, []).append(row.predicted)
        assert row.predicted >= sizing.floor * (1 - 1e-6)
    for values in by_n.values():
        assert all(a >= b for a, b in zip(values, values[1:]))
    assert sizing.choice is not None and sizing.choice.predicted <= 1.0


PUMA_TOML = """[robot]
name = "puma"
convention = "dh"
dh = [[90, 0, 0, 672], [0, 431.8, OFFSET, 0], [-90, 20.3, 0, 150.05], [90, 0, 0, 431.8], [-90, 0, 0, 0], [0, 0, 0, 56.5]]
joint_limits_deg = [[-160, 160], [-225, 45], [-45, 225], [-110, 170], [-100, 100], [-266, 266]]
[tool]
mass_kg = 1.5
cog_mm = [0, 0, 80]
tcp_mm = [0, 0, 150]
"""


@pytest.mark.slow
def test_a_drawing_off_beyond_its_tolerances_widens_the_prediction_to_the_real_error(tmp_path: Path) -> None:
    """Joints 2 and 3 are parallel: gravity sees the sum of their offsets only, and a 5° error in one is split by the prior."""
    runner = CliRunner()
    (tmp_path / "puma.toml").write_text(PUMA_TOML.replace("OFFSET", "0"))
    (tmp_path / "off.toml").write_text(PUMA_TOML.replace("OFFSET", "5"))
    run = lambda *args: runner.invoke(main, [str(a) for a in args])  # noqa: E731
    assert run("plan", "--robot", tmp_path / "puma.toml", "--n", "30", "--pool-size", "2000", "--seed", "1", "--out", tmp_path / "plan.csv").exit_code == 0
    result = run("simulate-recording", "--robot", tmp_path / "puma.toml", "--plan", tmp_path / "plan.csv", "--out", tmp_path / "rec.csv", "--truth-out", tmp_path / "truth.json", "--samples", "10", "--seed", "2")
    assert result.exit_code == 0, result.output
    result = run("calibrate", "--robot", tmp_path / "off.toml", "--data", tmp_path / "rec.csv", "--out", tmp_path / "cal.json")
    assert result.exit_code in (0, 4), result.output
    cal = json.loads((tmp_path / "cal.json").read_text())["calibration"]
    (conflict,) = [f for f in cal["plausibility"] if f["check"] == "prior_conflict"]
    assert "dtheta2_deg" in conflict["columns"] and conflict["severity"] == "note" and conflict["factor"] > 10
    predicted = cal["verdict_details"]["quantities"]["position"]["calibrated_rms_mm"]
    # the real error: the calibrated model of the wrong drawing against the true robot, at the plan's poses
    assert run("forward", "--robot", tmp_path / "off.toml", "--joints", tmp_path / "plan.csv", "--params", tmp_path / "cal.json", "--out", tmp_path / "cal_fk.csv").exit_code == 0
    assert run("forward", "--robot", tmp_path / "puma.toml", "--joints", tmp_path / "plan.csv", "--params", tmp_path / "truth.json", "--out", tmp_path / "true_fk.csv").exit_code == 0
    def tool(path: Path) -> np.ndarray:
        columns = _columns(path)
        return np.array([columns["x_mm"], columns["y_mm"], columns["z_mm"]], dtype=float).T
    real = float(np.sqrt(np.mean(np.sum((tool(tmp_path / "cal_fk.csv") - tool(tmp_path / "true_fk.csv")) ** 2, axis=1))))
    assert real > 5.0  # the split of the 5° sum is the prior's guess: centimetres of position error remain
    assert real / 3.0 < predicted < 3.0 * real, (predicted, real)  # before the widening: 2 mm predicted against 18 mm real


def _columns(path: Path) -> dict[str, list[str]]:
    """A written CSV (comment lines skipped) as column → values."""
    rows = list(csv.DictReader(line for line in path.read_text().splitlines() if not line.startswith("#")))
    return {key: [row[key] for row in rows] for key in rows[0]}

"""Calibrating from recorded data: the plan → record → calibrate → validate loop, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.calibrate import BIAS_NAMES, CalibrateSettings, CalibrationFailed, calibrate, identifiable_set, prepare
from wrenchcal.cli import main
from wrenchcal.design import select_configurations
from wrenchcal.jacobian import scaled_blocks
from wrenchcal.calibrate import augmented_predictor
from wrenchcal.recording import Recording
from wrenchcal.robots.medrue import MedRUE
from wrenchcal.simulate import RecordingModel, simulate_recording
from wrenchcal.study import make_pools


@pytest.fixture(scope="module")
def plan_setup(medrue: MedRUE):
    free = identifiable_set(medrue, CalibrateSettings())
    whole, _ = make_pools(medrue, 1500, np.random.default_rng(8))
    x0 = np.concatenate([medrue.params.nominal, np.zeros(6)])
    jac = augmented_predictor(medrue, whole.q)(x0).jacobian.reshape(len(whole), 6, -1)
    chosen = select_configurations(scaled_blocks(jac, free).blocks, 50, index="O1").indices
    q = whole.q[np.asarray(chosen)]
    return free, q, tuple(f"c{k:03d}" for k in range(len(q)))


def test_identified_set_keeps_the_centre_of_gravity(medrue: MedRUE, plan_setup) -> None:
    free, _, _ = plan_setup
    names = medrue.params.names + BIAS_NAMES
    chosen = {names[j] for j in free}
    assert {"xG", "yG", "zG", "m"} <= chosen and not {"xS", "yS", "zS"} & chosen
    assert set(BIAS_NAMES) <= chosen
    assert len(free) == 27 + 6


@pytest.mark.slow
def test_loop_recovers_truth_within_intervals_and_flags_planted_outliers(medrue: MedRUE, plan_setup) -> None:
    """Over seeded trials the 95% intervals cover the truth (parameters and mean bias) ≥ 90% of the time."""
    free, q, ids = plan_setup
    n_params = len(medrue.params)
    covered, total, flagged_right, false_flags = 0, 0, 0, 0
    trials = 12
    for seed in range(trials):
        sim = simulate_recording(medrue, q, ids, free[free < n_params], RecordingModel(samples=30), np.random.default_rng(100 + seed))
        outcome = calibrate(medrue, prepare(sim.recording, medrue), free=free)
        truth = np.concatenate([sim.p_actual, sim.bias + sim.drift * sim.recording.t.mean()])
        inside = (outcome.interval_95[free, 0] <= truth[free]) & (truth[free] <= outcome.interval_95[free, 1])
        covered += int(inside.sum())
        total += len(free)
        flagged = set(np.flatnonzero(outcome.flagged).tolist())
        flagged_right += int(set(sim.pulled.tolist()) <= flagged)
        false_flags += len(flagged - set(sim.pulled.tolist()))
    assert covered / total >= 0.90, covered / total
    assert flagged_right == trials
    assert false_flags <= 1


def test_noise_free_recording_recovers_parameters_exactly(medrue: MedRUE, plan_setup) -> None:
    free, q, ids = plan_setup
    n_params = len(medrue.params)
    model = RecordingModel(samples=3, sigma=(1e-9,) * 6, drift_force=0.0, drift_torque=0.0, spike_fraction=0.0, pulled_configurations=0)
    sim = simulate_recording(medrue, q, ids, free[free < n_params], model, np.random.default_rng(3))
    outcome = calibrate(medrue, prepare(sim.recording, medrue), free=free)
    np.testing.assert_allclose(outcome.p[free[free < n_params]], sim.p_actual[free[free < n_params]], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(outcome.bias, sim.bias, atol=1e-8)


def test_one_orientation_is_rank_deficient(medrue: MedRUE, plan_setup) -> None:
    free, q, ids = plan_setup
    same = np.repeat(q[:1], len(q), axis=0)
    rec = Recording(ids, same, np.arange(len(q)), medrue.forward(same).wrench + np.random.default_rng(0).normal(0, 0.01, (len(q), 6)), None, ())
    with pytest.raises(CalibrationFailed, match="rank-deficient"):
        calibrate(medrue, prepare(rec, medrue), free=free)


# --- command line ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def loop_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loop")
    runner = CliRunner()
    steps = [
        ["plan", "--n", "40", "--pool-size", "1000", "--out", str(folder / "plan.csv")],
        ["simulate-recording", "--plan", str(folder / "plan.csv"), "--out", str(folder / "rec.csv"), "--truth-out", str(folder / "truth.json"), "--seed", "2"],
        ["simulate-recording", "--plan", str(folder / "plan.csv"), "--out", str(folder / "holdout.csv"), "--seed", "3", "--samples", "20", "--actual", str(folder / "truth.json")],
        ["calibrate", "--data", str(folder / "rec.csv"), "--out", str(folder / "cal.json")],
    ]
    for args in steps:
        result = runner.invoke(main, args)
        assert result.exit_code == 0, (args, result.output)
    return folder


@pytest.mark.slow
def test_cli_loop_writes_a_complete_calibration(loop_files) -> None:
    cal = json.loads((loop_files / "cal.json").read_text())
    assert set(cal) >= {"parameters", "standard_errors", "sensor_bias", "sensor_bias_standard_errors", "intervals_95", "calibration"}
    assert set(cal["sensor_bias"]) == {"Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"}
    assert cal["calibration"]["status"].startswith("CONVERGED")
    assert 0.5 < cal["calibration"]["reduced_chi2"] < 2.0
    for name in ("cal_residuals.csv", "cal_report.md", "cal_report.html"):
        assert (loop_files / name).is_file()
    truth = json.loads((loop_files / "truth.json").read_text())
    assert sorted(cal["calibration"]["flagged"]) == sorted(truth["calibration"]["pulled_configurations"])
    # the calibrated file drives `forward`
    result = CliRunner().invoke(main, ["forward", "--joints", str(loop_files / "plan.csv"), "--params", str(loop_files / "cal.json"), "--out", str(loop_files / "fw.csv")])
    assert result.exit_code == 0, result.output  # a plan file reads as joints; its config_id is carried over
    written = (loop_files / "fw.csv").read_text().splitlines()
    assert written[0].startswith("config_id,q1_mm") and written[1].startswith("c001,")


@pytest.mark.slow
def test_cli_validate_improves_held_out_residuals(loop_files) -> None:
    result = CliRunner().invoke(main, ["validate", "--params", str(loop_files / "cal.json"), "--data", str(loop_files / "holdout.csv"), "--json", str(loop_files / "val.json")])
    assert result.exit_code == 0, result.output
    val = json.loads((loop_files / "val.json").read_text())
    assert val["torque_Nm"]["after"]["mean"] < 0.2 * val["torque_Nm"]["before"]["mean"]
    assert val["force_N"]["after"]["mean"] < 0.5 * val["force_N"]["before"]["mean"]


def _recording_text(loop_files: Path) -> list[str]:
    return (loop_files / "rec.csv").read_text().splitlines()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda lines: lines[:3] + [lines[3].replace(lines[3].split(",")[7], "nan", 1)] + lines[4:], "finite"),
        (lambda lines: lines[:3] + [lines[3].replace(lines[3].split(",")[7], "abc", 1)] + lines[4:], "not a number"),
        (lambda lines: [lines[2].replace("Fx_N", "Fx_kN")] + lines[3:], "Fx_kN"),
        (lambda lines: [lines[2].replace(",t_s", "")] + [line.rsplit(",", 1)[0] for line in lines[3:]] + [], None),
        (lambda lines: [lines[2].replace("q6_deg", "q7_deg")] + lines[3:], "q7_deg"),
        (lambda lines: [], "empty"),
        (lambda lines: lines[:3] + [lines[3].replace(lines[3].split(",")[1], "99999", 1)] + lines[4:], "differs from line"),
        (lambda lines: [lines[2]] + [",".join([r.split(",")[0], "0", "0", "0", "0", "0", "0"] + r.split(",")[7:]) for r in lines[3:]], "invalid configuration"),
    ],
)
def test_calibrate_bad_input(loop_files, tmp_path, mutate, message) -> None:
    lines = _recording_text(loop_files)
    (tmp_path / "bad.csv").write_text("\n".join(mutate(lines)) + "\n")
    out = tmp_path / "cal.json"
    result = CliRunner().invoke(main, ["calibrate", "--data", str(tmp_path / "bad.csv"), "--out", str(out)])
    if message is None:  # dropping the optional t_s column is fine
        assert result.exit_code == 0, result.output
        return
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error:")]
    assert len(errors) == 1 and message in errors[0], result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


@pytest.mark.slow
def test_rank_deficient_recording_exits_3_and_writes_nothing(loop_files, tmp_path) -> None:
    lines = _recording_text(loop_files)
    first_joints = lines[3].split(",")[1:7]
    rows = [",".join([r.split(",")[0]] + first_joints + r.split(",")[7:]) for r in lines[3:]]
    (tmp_path / "same.csv").write_text("\n".join([lines[2]] + rows) + "\n")
    result = CliRunner().invoke(main, ["calibrate", "--data", str(tmp_path / "same.csv"), "--out", str(tmp_path / "cal.json")])
    assert result.exit_code == 3 and "rank-deficient" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same.csv"]


@pytest.mark.slow
@pytest.mark.parametrize("poses", [3, 8])
def test_too_few_poses_get_the_same_answer_as_too_similar_ones(loop_files, tmp_path, poses) -> None:
    """1–5 poses (fewer rows than parameters) and 6–12 (rank-deficient) both exit 3, one line, nothing written."""
    lines = _recording_text(loop_files)
    keep = [f"c{k:03d}" for k in range(1, poses + 1)]
    (tmp_path / "few.csv").write_text("\n".join([lines[2]] + [line for line in lines[3:] if line.split(",")[0] in keep]) + "\n")
    result = CliRunner().invoke(main, ["calibrate", "--data", str(tmp_path / "few.csv"), "--out", str(tmp_path / "cal.json")])
    failures = [line for line in result.output.splitlines() if line.startswith("wrenchcal: calibration failed:")]
    assert result.exit_code == 3 and len(failures) == 1 and "rank-deficient" in failures[0], result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["few.csv"]


# --------------------------------------------------------------------------- the CLI is a thin layer over the library


@pytest.mark.slow
def test_validate_recording_is_what_the_cli_writes(loop_files, tmp_path) -> None:
    from wrenchcal.io import read_parameters, read_sensor_bias, write_json
    from wrenchcal.recording import read_recording
    from wrenchcal.robots.base import WRENCH_COLUMNS
    from wrenchcal.validate import validate_recording

    robot = MedRUE()
    params, data = loop_files / "cal.json", loop_files / "holdout.csv"
    cli = CliRunner().invoke(main, ["validate", "--params", str(params), "--data", str(data), "--json", str(tmp_path / "cli.json")])
    assert cli.exit_code == 0, cli.output
    p = read_parameters(params, robot.params, robot.name)
    result = validate_recording(robot, p, read_sensor_bias(params, WRENCH_COLUMNS), read_recording(data, robot), params_path=params, data_path=data)
    assert result.success and result.status == "ok" and "before" in result.message
    write_json(tmp_path / "api.json", result.as_dict())
    assert (tmp_path / "api.json").read_bytes() == (tmp_path / "cli.json").read_bytes()
    assert cli.stdout.splitlines() == result.table_lines()


@pytest.mark.slow
def test_make_plan_simulate_plan_and_calibrate_recording_are_what_the_cli_writes(loop_files, tmp_path) -> None:
    from wrenchcal.calibrate import calibrate_recording
    from wrenchcal.cli import calibration_side_files
    from wrenchcal.io import atomic_write, write_json, write_table
    from wrenchcal.plan import make_plan
    from wrenchcal.recording import read_recording
    from wrenchcal.report.calibration_report import ACCURACY_TABLE_COMMENT, RESIDUAL_TABLE_COMMENT, accuracy_columns

    robot = MedRUE()
    plan = make_plan(robot, 40, "O1", 0, pool_size=1000)  # the fixture's `plan --n 40 --pool-size 1000`
    assert plan.success and plan.status == "ok" and len(plan.config_ids) == 40
    write_table(tmp_path / "plan.csv", plan.columns(), comments=plan.comments())
    assert (tmp_path / "plan.csv").read_bytes() == (loop_files / "plan.csv").read_bytes()
    assert json.loads(json.dumps(plan.as_dict()))["n"] == 40

    from wrenchcal.recording import write_recording
    from wrenchcal.simulate import simulate_plan

    from wrenchcal.io import read_table

    # the fixture's `simulate-recording --seed 2`, on the plan as read back from its file (deg, rounded)
    numbers, texts, _ = read_table(loop_files / "plan.csv", ("config_id",) + robot.joints.columns, text_columns=("config_id",))
    q_file = np.column_stack([numbers[c] for c in robot.joints.columns]) * robot.joints.to_si
    sim = simulate_plan(robot, q_file, tuple(texts["config_id"]), seed=2)
    write_recording(tmp_path / "rec.csv", sim.recording, robot, comments=[f"robot: {robot.name}", f"simulated recording of {loop_files / 'plan.csv'} (seed 2)"])
    write_json(tmp_path / "truth.json", sim.truth_document(robot, description="simulated robot behind rec.csv (seed 2)"))
    for name in ("rec.csv", "truth.json"):
        assert (tmp_path / name).read_bytes() == (loop_files / name).read_bytes(), name

    result = calibrate_recording(robot, read_recording(loop_files / "rec.csv", robot), data_path=loop_files / "rec.csv")
    assert result.success and result.status.startswith("CONVERGED") and result.outcome.as_dict()["success"]
    out = tmp_path / "cal.json"
    sides = calibration_side_files(out)
    write_json(out, result.as_dict())
    write_table(sides["residuals"], result.residual_columns(robot), comments=[f"robot: {robot.name}", RESIDUAL_TABLE_COMMENT])
    write_table(sides["accuracy"], accuracy_columns(result.predicted), comments=[f"robot: {robot.name}", ACCURACY_TABLE_COMMENT])
    report = result.report(sides["residuals"].name, robot, {key: path for key, path in sides.items() if key.startswith("figure_")}, sides["accuracy"].name)
    with atomic_write(sides["report_md"]) as stream:
        stream.write(report.to_markdown())
    for name in ("cal.json", "cal_residuals.csv", "cal_accuracy.csv", "cal_report.md", "cal_residuals.png", "cal_correlation.png"):
        assert (tmp_path / name).read_bytes() == (loop_files / name).read_bytes(), name


@pytest.mark.slow  # the loop_files fixture runs plan, simulate-recording and calibrate
def test_no_figures_writes_no_png_removes_stale_ones_and_loads_no_matplotlib_or_scipy_optimize(loop_files, tmp_path) -> None:
    """`calibrate --no-figures`: the same parameter file, a report that says it has no figures, no PNG left of an earlier run."""
    import subprocess
    import sys

    from wrenchcal.cli import calibration_side_files

    out = tmp_path / "cal.json"
    sides = calibration_side_files(out)
    for key in ("figure_residuals", "figure_correlation"):
        sides[key].write_bytes(b"a figure of an earlier run")
    code = (
        "import sys\nfrom wrenchcal.cli import main\ntry:\n"
        f"    main(['calibrate', '--data', {str(loop_files / 'rec.csv')!r}, '--out', {str(out)!r}, '--no-figures'], standalone_mode=False)\n"
        "finally:\n    print(sorted(m for m in ('matplotlib', 'scipy.optimize', 'scipy.stats') if m in sys.modules))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[]"  # the robust fit is wrenchcal's own Gauss–Newton: no scipy.optimize
    assert "removed 2 figure(s) named after cal.json's stem, left by an earlier run" in run.stderr
    assert not any(path.exists() for key, path in sides.items() if key.startswith("figure_"))
    assert "written without its figures" in sides["report_md"].read_text() and "<img" not in sides["report_html"].read_text()
    with_figures, without = json.loads((loop_files / "cal.json").read_text()), json.loads(out.read_text())
    for entry in ("parameters", "standard_errors", "sensor_bias"):
        assert without[entry] == with_figures[entry]


@pytest.mark.slow  # the loop_files fixture runs plan, simulate-recording and calibrate
def test_a_robust_fit_that_does_not_converge_falls_back_to_scipy(loop_files, monkeypatch) -> None:
    """Where the robust Gauss–Newton fails (a recording the model is far from), scipy's trust region takes over: the same answer."""
    import dataclasses

    import wrenchcal.calibrate as calibrate_module
    from wrenchcal.calibrate import calibrate_recording
    from wrenchcal.recording import read_recording

    robot = MedRUE()
    recording = read_recording(loop_files / "rec.csv", robot)
    reference = calibrate_recording(robot, recording)
    methods = []
    real_identify = calibrate_module.identify

    def failing_robust_gauss_newton(*args, settings, **kwargs):
        result = real_identify(*args, settings=settings, **kwargs)
        methods.append((settings.method, settings.loss if settings.method == "gauss-newton" else settings.scipy.loss))
        if settings.method == "gauss-newton" and settings.loss != "linear":
            return dataclasses.replace(result, success=False)
        return result

    monkeypatch.setattr(calibrate_module, "identify", failing_robust_gauss_newton)
    fallback = calibrate_recording(robot, recording)
    assert ("scipy", "soft_l1") in methods and methods.index(("scipy", "soft_l1")) == methods.index(("gauss-newton", "soft_l1")) + 1
    assert fallback.outcome.flagged.tolist() == reference.outcome.flagged.tolist()
    se = reference.outcome.standard_errors
    informed = se > 0
    np.testing.assert_allclose((np.concatenate([fallback.outcome.p, fallback.outcome.bias]) - np.concatenate([reference.outcome.p, reference.outcome.bias]))[informed] / se[informed], 0.0, atol=1e-5)


@pytest.mark.slow  # the loop_files fixture runs plan, simulate-recording and calibrate
def test_no_figures_leaves_an_earlier_runs_figures_when_the_new_files_cannot_be_put_in_place(loop_files, tmp_path, monkeypatch) -> None:
    import wrenchcal.io as io
    from wrenchcal.cli import calibration_side_files

    out = tmp_path / "cal.json"
    sides = calibration_side_files(out)
    sides["figure_residuals"].write_bytes(b"a figure of an earlier run")

    def refuse(tmp: str, target: str) -> None:
        raise PermissionError(13, "Permission denied", target)

    monkeypatch.setattr(io, "_put_in_place", refuse)
    result = CliRunner().invoke(main, ["calibrate", "--data", str(loop_files / "rec.csv"), "--out", str(out), "--no-figures"])
    assert result.exit_code == 2, result.output
    assert "cannot put the outputs in place" in result.output
    assert "removed" not in result.output and "calibrated:" not in result.output
    assert sides["figure_residuals"].read_bytes() == b"a figure of an earlier run"


@pytest.mark.slow  # the loop_files fixture runs plan, simulate-recording and calibrate
def test_no_figures_names_a_stale_figure_it_cannot_remove_and_writes_everything_else(loop_files, tmp_path, monkeypatch) -> None:
    from wrenchcal.cli import calibration_side_files

    out = tmp_path / "cal.json"
    sides = calibration_side_files(out)
    for key in ("figure_residuals", "figure_parameters"):
        sides[key].write_bytes(b"a figure of an earlier run")
    real_unlink = Path.unlink

    def unlink(self, missing_ok=False):
        if self.name == sides["figure_parameters"].name:
            raise PermissionError(1, "Operation not permitted")
        return real_unlink(self, missing_ok)

    monkeypatch.setattr(Path, "unlink", unlink)
    result = CliRunner().invoke(main, ["calibrate", "--data", str(loop_files / "rec.csv"), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "could not remove 1 figure(s) of an earlier run, which do not match the new files: cal_parameters.png (Operation not permitted)" in result.output
    assert not sides["figure_residuals"].exists() and sides["figure_parameters"].exists()
    assert all(sides[key].is_file() for key in ("residuals", "accuracy", "report_md", "report_html")) and out.is_file()

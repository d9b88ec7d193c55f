"""The calibration report (``calibrate``'s ``_report.md`` / ``_report.html`` and figures): built from the files written."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import calibration_side_files, main
from wrenchcal.io import read_table
from wrenchcal.report.calibration_report import COG_KEYS, FIGURES, figure_data, tool_in_sensor_frame
from wrenchcal.robots import get_robot
from wrenchcal.robots.base import WRENCH_COLUMNS

#: A full MedRUE and UR5e calibration builds the reports (a module fixture, ~15 s): with the slow tests.
pytestmark = pytest.mark.slow

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> Path:
    """A MedRUE recording (24 configurations, 10 samples each) calibrated by the CLI: the folder of its files."""
    folder = tmp_path_factory.mktemp("calreport")
    runner = CliRunner()
    for args in (
        ["plan", "--n", "24", "--pool-size", "1000", "--seed", "1", "--out", str(folder / "plan.csv")],
        ["simulate-recording", "--plan", str(folder / "plan.csv"), "--out", str(folder / "rec.csv"), "--seed", "2", "--samples", "10"],
        ["calibrate", "--data", str(folder / "rec.csv"), "--out", str(folder / "cal.json")],
    ):
        result = runner.invoke(main, args)
        assert result.exit_code == 0, (args, result.output)
    return folder


def _tables(folder: Path) -> tuple[dict, dict, dict]:
    """cal.json and the residual and accuracy tables as read back from the files."""
    document = json.loads((folder / "cal.json").read_text())
    wrench = [f"{prefix}residual_{c}" for prefix in ("", "before_") for c in WRENCH_COLUMNS]
    numbers, texts, _ = read_table(folder / "cal_residuals.csv", ["config_id", "samples", "dropped", *wrench, "chi2", "flagged", "used"], text_columns=("config_id", "flagged", "used"))
    residuals = {**numbers, **texts}
    numbers, texts, _ = read_table(folder / "cal_accuracy.csv", ["workspace", "predicted_position_error_mm"], text_columns=("workspace",))
    return document, residuals, {**numbers, **texts}


def test_every_side_file_is_written_and_every_file_the_report_names_exists(calibrated: Path) -> None:
    sides = calibration_side_files(calibrated / "cal.json")
    assert set(FIGURES) <= set(sides)
    for path in sides.values():
        assert path.is_file(), path.name
    for key in FIGURES:
        assert sides[key].read_bytes().startswith(PNG_MAGIC), key
    markdown = sides["report_md"].read_text()
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)
    assert sorted(images) == sorted(sides[key].name for key in FIGURES)
    html = sides["report_html"].read_text()
    named = set(re.findall(r"<code>([\w.\-]+\.(?:csv|json|png))</code>", html)) | set(re.findall(r"`([\w.\-]+\.(?:csv|json|png))`", markdown))
    assert {"cal_residuals.csv", "cal_accuracy.csv", "rec.csv"} <= named
    for name in named - {"rec.csv"}:
        assert (calibrated / name).is_file(), name
    # the HTML is self-contained: each figure embedded, byte for byte the side file
    embedded = [base64.b64decode(data) for data in re.findall(r'src="data:image/png;base64,([^"]+)"', html)]
    assert sorted(embedded) == sorted(sides[key].read_bytes() for key in FIGURES)


def test_the_verdict_and_its_reason_come_first(calibrated: Path) -> None:
    cal = json.loads((calibrated / "cal.json").read_text())["calibration"]
    lines = (calibrated / "cal_report.md").read_text().splitlines()
    assert lines[2] == f"## Verdict: {cal['verdict']}"
    assert cal["verdict_reason"][1:] in lines[4]
    html = (calibrated / "cal_report.html").read_text()
    assert html.index(f"<h2>Verdict: {cal['verdict']}</h2>") < html.index("<h2>", html.index("</h1>")) + 1
    assert "CONVERGED" not in (calibrated / "cal_report.md").read_text()  # the solver's words stay in the JSON
    assert cal["status"].startswith("CONVERGED")


def _markdown_rows(markdown: str) -> dict[str, list[str]]:
    """Table rows of the report keyed by their first cell."""
    rows: dict[str, list[str]] = {}
    for line in markdown.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.setdefault(cells[0], cells)
    return rows


def test_every_parameter_row_shows_the_drawing_and_the_calibrated_value(calibrated: Path) -> None:
    document = json.loads((calibrated / "cal.json").read_text())
    prior = document["calibration"]["prior"]["parameters"]
    robot = get_robot("medrue")
    assert set(prior) == set(robot.params.file_keys) | {f"bias_{c}" for c in WRENCH_COLUMNS}
    rows = _markdown_rows((calibrated / "cal_report.md").read_text())
    for key, entry in prior.items():
        row = rows[key]
        value = document["parameters"][key] if key in document["parameters"] else document["sensor_bias"][key.removeprefix("bias_")]
        decimals = len(row[1].partition(".")[2])
        assert float(row[1]) == pytest.approx(entry["drawing"], abs=0.51 * 10**-decimals), key
        assert float(row[2]) == pytest.approx(value, abs=0.51 * 10**-decimals), key
        assert row[7] == ("yes" if key in document["calibration"]["prior"]["informed_by_data"] else "no")
    for key, why in document["calibration"]["not_identified"].items():
        assert rows[key][-1] == why


def test_the_figures_data_are_the_files_values(calibrated: Path) -> None:
    document, residuals, accuracy = _tables(calibrated)
    cal = document["calibration"]
    data = figure_data(document, residuals, accuracy)
    # residuals: the composed force and torque of the CSV's columns; the flags the JSON's
    force = np.sqrt(sum(residuals[f"residual_{c}"] ** 2 for c in WRENCH_COLUMNS[:3]))
    np.testing.assert_array_equal(data.residual_after["force"], force)
    assert [c for c, f in zip(data.config_ids, data.flagged) if f] == cal["flagged"]
    assert data.residual_before is not None
    # the "before" columns are the drawing's model with the calibrated bias: before − after = model(calibrated) − model(drawing)
    robot = get_robot("medrue")
    q = np.array(cal["poses"]["joints"]) * robot.joints.to_si
    p_cal = np.array([document["parameters"][k] for k in robot.params.file_keys]) / robot.params.si_to_file_factor()
    difference = robot.forward(q, p_cal).wrench - robot.forward(q, robot.params.nominal).wrench
    measured_before = np.column_stack([residuals[f"before_residual_{c}"] for c in WRENCH_COLUMNS])
    measured_after = np.column_stack([residuals[f"residual_{c}"] for c in WRENCH_COLUMNS])
    np.testing.assert_allclose(measured_before - measured_after, difference, atol=1e-9)
    # parameter changes: back to the JSON's values through the prior's drawing and σ
    prior = cal["prior"]["parameters"]
    for key, change, low in zip(data.parameter_keys, data.change, data.low):
        value = document["parameters"].get(key, document["sensor_bias"].get(key.removeprefix("bias_")))
        assert change * prior[key]["prior_sigma"] + prior[key]["drawing"] == pytest.approx(value, abs=1e-9)
        assert low * prior[key]["prior_sigma"] + prior[key]["drawing"] == pytest.approx(document["intervals_95"][key][0], abs=1e-9)
    # correlation: symmetric, unit diagonal, the covariance normalised
    corr = data.correlation
    np.testing.assert_allclose(np.diag(corr), 1.0, rtol=1e-12)
    np.testing.assert_allclose(corr, corr.T, atol=1e-12)
    cov = np.array(cal["covariance"]["matrix"])
    assert corr[0, 1] == pytest.approx(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]))
    # accuracy: the table's values give the JSON's RMS and largest value
    for name, errors in data.accuracy_mm.items():
        assert np.sqrt(np.mean(errors**2)) == pytest.approx(cal["predicted_position_rms_mm"][name]["rms"], rel=1e-12)
        assert np.max(errors) == pytest.approx(cal["predicted_position_rms_mm"][name]["max"], rel=1e-12)
    assert set(data.accuracy_mm) == {"whole", "target"}
    # before / after: the verdict's quantities
    assert data.quantity_labels == tuple(cal["verdict_details"]["quantities"])
    assert data.drawing_rms[0] == cal["verdict_details"]["quantities"]["position"]["drawing_rms_mm"]


def test_the_tool_is_in_the_sensor_frame_with_its_interval(calibrated: Path) -> None:
    document = json.loads((calibrated / "cal.json").read_text())
    cog, cov = tool_in_sensor_frame(document)
    np.testing.assert_allclose(cog, document["calibration"]["tool"]["cog_sensor_frame_mm"], atol=1e-9)
    # the propagated covariance equals J Σ Jᵀ with a finite-difference J
    keys = document["calibration"]["covariance"]["keys"]
    matrix = np.array(document["calibration"]["covariance"]["matrix"])
    index = [keys.index(k) for k in COG_KEYS]
    jac = np.zeros((3, len(COG_KEYS)))
    for k, key in enumerate(COG_KEYS):
        shifted = [json.loads(json.dumps(document)) for _ in range(2)]
        shifted[0]["parameters"][key] += 1e-4
        shifted[1]["parameters"][key] -= 1e-4
        jac[:, k] = (tool_in_sensor_frame(shifted[0])[0] - tool_in_sensor_frame(shifted[1])[0]) / 2e-4
    np.testing.assert_allclose(cov, jac @ matrix[np.ix_(index, index)] @ jac.T, rtol=1e-5, atol=1e-12)
    rows = _markdown_rows((calibrated / "cal_report.md").read_text())
    for axis, value, se in zip("xyz", cog, np.sqrt(np.diag(cov))):
        row = rows[f"centre of gravity {axis}, sensor frame (mm)"]
        assert float(row[1]) == pytest.approx(value, abs=0.51 * 10 ** -len(row[1].partition(".")[2]))
        assert float(row[2]) == pytest.approx(se, rel=0.05)
        low, high = (float(v) for v in row[3].strip("[]").split(","))
        assert low < value < high and (high - low) == pytest.approx(2 * 1.96 * se, rel=0.05)
    # one frame only: no other CoG row
    assert not [k for k in rows if "centre of gravity" in k and "sensor frame" not in k]

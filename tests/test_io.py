"""Parameter files, CSV tables and the `forward` command."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from wrenchcal.cli import main
from wrenchcal.io import InputError, read_parameters, read_table, write_parameters, write_table
from wrenchcal.robots.medrue import MEDRUE_PARAMETERS, MedRUE

JOINTS = ["q1_mm", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"]


def test_parameter_file_round_trip(tmp_path, perturbed_params) -> None:
    path = tmp_path / "p.json"
    write_parameters(path, MEDRUE_PARAMETERS, "medrue", perturbed_params)
    data = json.loads(path.read_text())
    assert data["parameters"]["A1y_mm"] == pytest.approx(perturbed_params[0] * 1e3)
    assert "alpha0_deg" in data["parameters"] and "m_kg" in data["parameters"]
    np.testing.assert_allclose(read_parameters(path, MEDRUE_PARAMETERS, "medrue"), perturbed_params, rtol=1e-15)


def _nominal_mapping() -> dict:
    return MEDRUE_PARAMETERS.to_file_units(MEDRUE_PARAMETERS.nominal)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(bogus_mm=1.0), "unknown key.*bogus_mm"),
        (lambda d: d.pop("L12_mm"), "missing key.*L12_mm"),
        (lambda d: d.update(m_kg="heavy"), "non-finite or non-numeric.*m_kg"),
        (lambda d: d.update(m_kg=float("nan")), "non-finite or non-numeric.*m_kg"),
        (lambda d: d.update(A1y=1.0), "unknown key.*A1y"),  # a key without its unit
        (lambda d: d.update(m_kg=-1.5), r"a mass must be positive: m_kg = -1.5"),
        (lambda d: d.update(m_kg=0), r"a mass must be positive: m_kg = 0"),
    ],
)
def test_bad_parameter_files_name_the_key(tmp_path, edit, message) -> None:
    values = _nominal_mapping()
    edit(values)
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"robot": "medrue", "parameters": values}))
    with pytest.raises(InputError, match=message):
        read_parameters(path, MEDRUE_PARAMETERS, "medrue")


def test_bare_parameter_mapping_is_accepted(tmp_path) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_nominal_mapping()))
    np.testing.assert_allclose(read_parameters(path, MEDRUE_PARAMETERS, "medrue"), MEDRUE_PARAMETERS.nominal, rtol=1e-15)


def test_table_round_trip_is_exact(tmp_path) -> None:
    rng = np.random.default_rng(0)
    values = rng.normal(size=50) * 10.0 ** rng.integers(-8, 8, 50)
    write_table(tmp_path / "t.csv", {"a_mm": values, "ok": values > 0}, comments=["robot: medrue"])
    numbers, _, comments = read_table(tmp_path / "t.csv", ["a_mm"], ["ok"], text_columns=["ok"])
    np.testing.assert_array_equal(numbers["a_mm"], values)
    assert comments == ["robot: medrue"]


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_table_reader_never_crashes(tmp_path_factory, text) -> None:
    """Any text either reads or raises InputError with a one-line message."""
    path = tmp_path_factory.mktemp("fuzz") / "x.csv"
    path.write_text(text, encoding="utf-8")
    try:
        numbers, _, _ = read_table(path, ["a_mm"])
    except InputError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.all(np.isfinite(numbers["a_mm"]))


def _write_joints(path, rows, header=JOINTS) -> None:
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)


def test_forward_command_gives_the_model_numbers(tmp_path, valid_q) -> None:
    robot = MedRUE()
    q_file = valid_q[:5] / robot.joints.to_si
    _write_joints(tmp_path / "q.csv", q_file.tolist() + [[0, 0, 180, 0, 180, 0]])
    result = CliRunner().invoke(main, ["forward", "--joints", str(tmp_path / "q.csv"), "--out", str(tmp_path / "out.csv")])
    assert result.exit_code == 0, result.output
    numbers, texts, _ = read_table(
        tmp_path / "out.csv",
        JOINTS + ["x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz", "Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm", "valid"],
        text_columns=["x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz", "Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm", "valid"],
    )
    header = (tmp_path / "out.csv").read_text().splitlines()[0].split(",")
    assert header[6:13] == ["x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz"]  # orientation right after the position
    assert texts["valid"] == ["true"] * 5 + ["false"]
    assert texts["Fx_N"][5] == ""  # a five-bar that cannot close has no wrench
    expected = robot.forward(q_file * robot.joints.to_si)
    fx = np.array([float(v) for v in texts["Fx_N"][:5]])
    x = np.array([float(v) for v in texts["x_mm"][:5]])
    np.testing.assert_allclose(fx, expected.wrench[:5, 0], rtol=1e-15)
    np.testing.assert_allclose(x, expected.position[:5, 0] * 1e3, rtol=1e-15)
    np.testing.assert_array_equal(numbers["q2_deg"], q_file[:, 1].tolist() + [0.0])
    quat = np.array([[float(texts[c][k]) for c in ("qw", "qx", "qy", "qz")] for k in range(5)])
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, rtol=1e-15)
    w, x_, y, z = quat.T  # the rotation of the quaternion is the model's tool orientation
    from_quat = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x_ * y - w * z), 2 * (x_ * z + w * y)], axis=-1),
        np.stack([2 * (x_ * y + w * z), 1 - 2 * (x_ * x_ + z * z), 2 * (y * z - w * x_)], axis=-1),
        np.stack([2 * (x_ * z - w * y), 2 * (y * z + w * x_), 1 - 2 * (x_ * x_ + y * y)], axis=-1),
    ], axis=-2)
    np.testing.assert_allclose(from_quat, expected.rotation[:5], atol=1e-14)
    assert texts["qw"][5] == ""


def test_forward_with_params_file(tmp_path, valid_q, perturbed_params) -> None:
    robot = MedRUE()
    _write_joints(tmp_path / "q.csv", (valid_q[:3] / robot.joints.to_si).tolist())
    write_parameters(tmp_path / "p.json", MEDRUE_PARAMETERS, "medrue", perturbed_params)
    result = CliRunner().invoke(main, ["forward", "--joints", str(tmp_path / "q.csv"), "--params", str(tmp_path / "p.json"), "--out", str(tmp_path / "o.csv")])
    assert result.exit_code == 0, result.output
    numbers, _, _ = read_table(tmp_path / "o.csv", JOINTS + ["x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz", "Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm"], ["valid"], text_columns=["valid"])
    np.testing.assert_allclose(numbers["Tz_Nm"], robot.forward(valid_q[:3], perturbed_params).wrench[:, 5], rtol=1e-12)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg\n0,1,2,3,4\n", "missing column.*q6_deg"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,q7_deg\n0,1,2,3,4,5,6\n", "unknown column.*q7_deg"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,1,abc,3,4,5\n", "line 2: column q3_deg: not a number"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,1,nan,3,4,5\n", "not a finite number"),
        ("", "empty file"),
        ("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n", "no data rows"),
        ("q1_m,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad\n0,1,2,3,4,5\n", "unknown column.*q1_m"),
    ],
)
def test_forward_bad_input_is_one_line_exit_2_no_output(tmp_path, content, message) -> None:
    (tmp_path / "q.csv").write_text(content)
    out = tmp_path / "out.csv"
    result = CliRunner().invoke(main, ["forward", "--joints", str(tmp_path / "q.csv"), "--out", str(out)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("wrenchcal: error:")
    import re

    assert re.search(message, lines[0]), lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [tmp_path / "q.csv"]


def test_forward_missing_file_and_bad_params(tmp_path) -> None:
    result = CliRunner().invoke(main, ["forward", "--joints", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o.csv")])
    assert result.exit_code == 2 and "no such file" in result.output
    _write_joints(tmp_path / "q.csv", [[0, 60, 120, 60, 120, 0]])
    (tmp_path / "p.json").write_text("{not json")
    result = CliRunner().invoke(main, ["forward", "--joints", str(tmp_path / "q.csv"), "--params", str(tmp_path / "p.json"), "--out", str(tmp_path / "o.csv")])
    assert result.exit_code == 2 and "not a JSON parameter file" in result.output
    assert not (tmp_path / "o.csv").exists()


def test_every_command_has_help() -> None:
    runner = CliRunner()
    assert runner.invoke(main, ["--help"]).exit_code == 0
    for name in main.commands:
        result = runner.invoke(main, [name, "--help"])
        assert result.exit_code == 0 and "Usage" in result.output, name

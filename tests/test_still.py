"""`wrenchcal still`: two time-series logs (joints, wrench) with their own clocks cut into a recording."""

from __future__ import annotations

import math
import re
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main
from wrenchcal.io import InputError
from wrenchcal.recording import StillnessSettings, read_recording, still_windows
from wrenchcal.robots import get_robot
from wrenchcal.robots.base import WRENCH_COLUMNS
from wrenchcal.timeseries import logs_to_recording

ROBOT = get_robot("medrue")
#: Encoder and F/T steps of the synthetic logs: 1e-5 m, 1e-4 rad; 1/32 N, 1/2048 N·m.
JOINT_STEP = np.where(np.array(ROBOT.joints.kinds) == "length", 1e-5, 1e-4)
WRENCH_STEP = np.array([1 / 32] * 3 + [1 / 2048] * 3)
#: Names of the joints in a controller's own log (radians, metres), plus a column the robot lacks.
RAW_NAMES = ["rail", "left_a", "left_c", "right_a", "right_c", "wrist"]
SETTINGS = StillnessSettings()


@dataclass(frozen=True)
class Logs:
    """A synthetic session: holds at ``poses`` from ``holds[k][0]`` to ``holds[k][1]`` (s)."""

    t_joint: np.ndarray
    q: np.ndarray  # quantised, SI
    t_wrench: np.ndarray
    wrench: np.ndarray  # quantised
    poses: np.ndarray
    holds: list[tuple[float, float]]


def _speed_to(a: np.ndarray, b: np.ndarray, fraction: float) -> float:
    """Duration of a linear move from ``a`` to ``b`` whose fastest joint runs at ``fraction`` of 0.2 rad/s (40 mm/s)."""
    top = np.where(np.array(ROBOT.joints.kinds) == "length", 0.04, 0.2) * fraction
    return float(np.max(np.abs(b - a) / top))


def make_logs(poses: np.ndarray, rng: np.random.Generator, *, wrench_hz: float = 500.0, wrench_offset_s: float = 0.0037) -> Logs:
    """Joints at 100 Hz (±0.3 ms jitter), wrench at ``wrench_hz`` on the same time base, shifted by ``wrench_offset_s``.

    The robot holds each pose 2.5–4 s and moves between poses linearly and
    slowly (fastest joint 0.1–0.2 rad/s). After the second pose it creeps for 2 s at twice
    the still limit (5 mrad/s), and stops for 0.6 s (< min_still_s) halfway to
    the third pose: neither is a window. Readings are quantised after noise
    (σ a third of an encoder count, 0.05 N and 0.0025 N·m); the wrench carries
    a bias and follows the gravity wrench of the moving robot.
    """
    knots_t, knots_q, holds = [0.0], [poses[0]], []
    t = 0.0
    for k, pose in enumerate(poses):
        hold = float(rng.uniform(2.5, 4.0))
        if k:
            previous = knots_q[-1]
            if k == 2:  # a slow creep, then a short stop halfway
                creep = previous.copy()
                creep[2] += 2 * SETTINGS.max_joint_speed["angle"] * 2.0
                t += 2.0
                knots_t.append(t)
                knots_q.append(creep)
                middle = 0.5 * (creep + pose)
                t += _speed_to(creep, middle, 0.25)
                knots_t += [t, t + 0.6]
                knots_q += [middle, middle]
                t += 0.6
                previous = middle
            t += _speed_to(previous, pose, float(rng.uniform(0.5, 1.0)))  # 0.1 to 0.2 rad/s
            knots_t.append(t)
            knots_q.append(pose)
        holds.append((t, t + hold))
        t += hold
        knots_t.append(t)
        knots_q.append(pose)
    knots_t, knots_q = np.array(knots_t), np.array(knots_q)

    def path(times: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(times, knots_t, knots_q[:, j]) for j in range(knots_q.shape[1])])

    n = int(t / 0.01)
    t_joint = np.arange(n) * 0.01 + rng.uniform(-3e-4, 3e-4, n)
    q = np.round((path(t_joint) + rng.normal(0.0, 1.0, (t_joint.size, 6)) * JOINT_STEP / 3) / JOINT_STEP) * JOINT_STEP
    t_wrench = np.arange(-0.4 + wrench_offset_s, t + 0.7, 1.0 / wrench_hz)
    along = ROBOT.forward(path(t_wrench)).wrench
    along = np.where(np.isfinite(along), along, 0.0)
    bias = np.array([0.8, -0.3, 1.1, 0.02, -0.01, 0.005])
    noisy = along + bias + rng.normal(0.0, 1.0, along.shape) * np.array([0.05] * 3 + [0.0025] * 3)
    wrench = np.round(noisy / WRENCH_STEP) * WRENCH_STEP
    return Logs(t_joint, q, t_wrench, wrench, poses, holds)


def write_logs(folder: Path, logs: Logs, *, raw: bool = False, time_column: str = "t") -> tuple[Path, Path]:
    """The joint log in the robot's file columns (mm, deg), or ``raw``: rad/m under RAW_NAMES plus a gripper column."""
    joints, wrench = folder / "joints.csv", folder / "wrench.csv"
    if raw:
        header = [time_column, "gripper_mm", *RAW_NAMES[::-1]]  # other order than the robot's: --joint-columns names them
        rows = [[t, 42.0, *q[::-1]] for t, q in zip(logs.t_joint, logs.q)]
    else:
        header = [time_column, *ROBOT.joints.columns]
        rows = [[t, *q] for t, q in zip(logs.t_joint, logs.q / ROBOT.joints.to_si)]
    lines = ["# controller log", ",".join(header)] + [",".join(repr(float(v)) for v in row) for row in rows]
    joints.write_text("\n".join(lines) + "\n")
    lines = [",".join([time_column, *WRENCH_COLUMNS])] + [",".join(repr(float(v)) for v in (t, *w)) for t, w in zip(logs.t_wrench, logs.wrench)]
    wrench.write_text("\n".join(lines) + "\n")
    return joints, wrench


@pytest.fixture(scope="module")
def logs(valid_q) -> Logs:
    return make_logs(valid_q[:5], np.random.default_rng(7))


@pytest.fixture(scope="module")
def log_files(tmp_path_factory, logs) -> dict[str, tuple[Path, Path]]:
    """The logs written once: in file units, and raw (rad, other column order, a gripper column)."""
    folder = tmp_path_factory.mktemp("logs")
    (folder / "units").mkdir()
    (folder / "raw").mkdir()
    return {"units": write_logs(folder / "units", logs), "raw": write_logs(folder / "raw", logs, raw=True)}


@pytest.fixture(scope="module")
def small_log_files(tmp_path_factory, valid_q) -> dict[str, tuple[Path, Path]]:
    """Shorter logs (three poses, wrench at 100 Hz) for the bad-input cases, which do not depend on the rates."""
    small = make_logs(valid_q[:3], np.random.default_rng(7), wrench_hz=100.0)
    folder = tmp_path_factory.mktemp("small_logs")
    (folder / "units").mkdir()
    (folder / "raw").mkdir()
    return {"units": write_logs(folder / "units", small), "raw": write_logs(folder / "raw", small, raw=True)}


def _copy(files: tuple[Path, Path], folder: Path) -> tuple[Path, Path]:
    copies = []
    for path in files:
        copies.append(folder / path.name)
        shutil.copyfile(path, copies[-1])
    return copies[0], copies[1]


def _check(rec, logs: Logs, wrench_hz: float, settings: StillnessSettings = SETTINGS) -> None:
    assert rec.config_ids == tuple(f"w{k:03d}" for k in range(len(logs.poses)))  # neither the creep nor the short stop
    assert np.all(np.abs(rec.q - logs.poses) < JOINT_STEP), rec.q - logs.poses  # within one encoder count
    # Window edges: within 30 ms of the holds', except where a move starts slowly: a move at speed v
    # shows over speed_span_s = 0.1 s only after 0.1 s * limit / v, i.e. 50 ms for the creep at twice the limit.
    late = [0.05 if k == 1 else 0.01 for k in range(len(logs.holds))]
    expected = np.array([(b - a - settings.settle_s) * wrench_hz for a, b in logs.holds])
    assert np.all(np.abs(rec.counts - expected) <= (0.02 + np.array(late)) * wrench_hz + 1), (rec.counts, expected)
    for k, (a, b) in enumerate(logs.holds):
        t_k = rec.t[rec.sample_config == k]
        assert a + settings.settle_s - 0.02 < t_k.min() and t_k.max() < b + late[k]
    truth = ROBOT.forward(logs.poses).wrench + np.array([0.8, -0.3, 1.1, 0.02, -0.01, 0.005])
    assert np.all(np.abs(rec.mean_wrench - truth) < [0.02] * 3 + [0.001] * 3), rec.mean_wrench - truth


@pytest.mark.parametrize("wrench_hz", [pytest.param(500.0, marks=pytest.mark.slow), 100.0])
def test_logs_in_file_units_give_the_planted_poses(tmp_path, valid_q, wrench_hz) -> None:
    logs = make_logs(valid_q[:5], np.random.default_rng(int(wrench_hz)), wrench_hz=wrench_hz)
    joints, wrench = write_logs(tmp_path, logs)
    rec = logs_to_recording(joints, wrench, ROBOT)
    _check(rec, logs, wrench_hz)
    assert any("joint log: controller log" in c for c in rec.comments)
    assert any(c.startswith("stillness:") and "speed_span_s 0.1 s" in c for c in rec.comments)


@pytest.mark.slow
def test_raw_logs_with_joint_columns_in_radians_and_t_s(tmp_path, logs, log_files) -> None:
    joints, wrench = _copy(log_files["raw"], tmp_path)
    for path in (joints, wrench):
        _edit(path, lambda ls: [line.replace("t,", "t_s,", 1) if not line.startswith("#") and "_" in line else line for line in ls])
    rec = logs_to_recording(joints, wrench, ROBOT, joint_columns=RAW_NAMES)
    _check(rec, logs, 500.0)
    same = logs_to_recording(*log_files["units"], ROBOT)
    np.testing.assert_allclose(rec.q, same.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.wrench, same.wrench)


def test_quantised_positions_need_a_speed_span(logs) -> None:
    """10 ms differences read one encoder count as 10 mrad/s, twice the limit: no window at all."""
    assert len(still_windows(logs.t_joint, logs.q, ROBOT.joints, SETTINGS)) == len(logs.poses)
    assert len(still_windows(logs.t_joint, logs.q, ROBOT.joints, StillnessSettings(speed_span_s=0.0))) == 0


def test_gaps_in_the_joint_log_break_windows(logs) -> None:
    a, _ = logs.holds[1]
    keep = ~((logs.t_joint > a + 1.3) & (logs.t_joint < a + 1.9))  # 0.6 s without joint samples
    with_gap = still_windows(logs.t_joint[keep], logs.q[keep], ROBOT.joints, StillnessSettings(max_gap_s=0.5))
    assert not np.any((with_gap[:, 0] < a + 1.6) & (with_gap[:, 1] > a + 1.6))
    assert np.any(np.isclose(with_gap[:, 1], a + 1.3, atol=0.011))  # the window before the gap ends at its last sample
    without = still_windows(logs.t_joint[keep], logs.q[keep], ROBOT.joints, SETTINGS)  # no limit: the gap is inside a window
    assert len(without) == len(logs.poses) and np.any((without[:, 0] < a + 1.6) & (without[:, 1] > a + 1.6))


def test_cli_still_writes_the_recording(tmp_path, logs, log_files) -> None:
    joints, wrench = log_files["units"]
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out), "--robot", "medrue"])
    assert result.exit_code == 0, result.output
    assert f"wrote {out}: {len(logs.poses)} still windows" in result.stderr
    rec = read_recording(out, ROBOT)
    _check(rec, logs, 500.0)
    assert "robot: medrue" in rec.comments


def _edit(path: Path, change) -> Path:
    path.write_text("\n".join(change(path.read_text().splitlines())) + "\n")
    return path


def _swap_rows(lines: list[str], i: int) -> list[str]:
    lines = list(lines)
    lines[i], lines[i + 1] = lines[i + 1], lines[i]
    return lines


def _cell(lines: list[str], row: int, col: int, value: str) -> list[str]:
    lines = list(lines)
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)
    return lines


BAD = [
    ("joints", lambda ls: [ls[0], ls[1].replace("t,", "time,")] + ls[2:], r"joints.csv: no time column t or t_s \(seconds\) in the joint log \(columns there: time, q1_mm"),
    ("wrench", lambda ls: [ls[0].replace("t,", "t_ms,")] + ls[1:], r"wrench.csv: column t_ms: wrenchcal expects t or t_s \(seconds\)"),
    ("joints", lambda ls: [ls[0], ls[1].replace("t,", "t,t_s,")] + [r.replace(",", ",0,", 1) for r in ls[2:]], "both t and t_s"),
    ("joints", lambda ls: _swap_rows(ls, 500), r"joints.csv: line 502: t = [\d.]+ s after [\d.]+ s; joint log times must strictly increase$"),
    ("wrench", lambda ls: _swap_rows(ls, 500), r"wrench.csv: line 502: t = [\d.]+ s after [\d.]+ s; wrench log times must never decrease$"),
    ("joints", lambda ls: _cell(ls, 300, 3, "nan"), r"joints.csv: line 301: column q3_deg: not a finite number: 'nan'"),
    ("wrench", lambda ls: _cell(ls, 300, 1, "abc"), r"wrench.csv: line 301: column Fx_N: not a number: 'abc'"),
    ("joints", lambda ls: [ls[0], ls[1] + ",gripper"] + [r + ",1" for r in ls[2:]], r"joints.csv: unknown column\(s\): gripper \(expected t \(or t_s\), q1_mm"),
    ("joints", lambda ls: [ls[0], ls[1].replace("q2_deg", "q2_rad")] + ls[2:], r"column q2_rad: wrenchcal expects q2_deg \(degrees\)"),
    ("wrench", lambda ls: [ls[0].replace(",Tz_Nm", "")] + [r.rsplit(",", 1)[0] for r in ls[1:]], r"wrench.csv: missing column\(s\): Tz_Nm"),
    ("wrench", lambda ls: [ls[0]] + [",".join([repr(float(r.split(",")[0]) + 1e4), *r.split(",")[1:]]) for r in ls[1:]], r"wrench.csv: no time in common with the joint log: wrench \d+\.\d+ s to \d+\.\d+ s, joints -?[\d.e-]+ s to"),
    ("wrench", lambda ls: ["# only comments"], r"wrench.csv: empty file \(expected a header with columns t \(or t_s\), Fx_N"),
    ("wrench", lambda ls: ls[:1], "wrench.csv: no data rows"),
]


@pytest.mark.parametrize(("which", "change", "message"), BAD, ids=[
    "no-time", "time-unit", "two-times", "joint-order", "wrench-order", "nan", "text", "unknown-column", "joint-unit", "missing-column", "no-overlap", "empty", "no-rows",
])
def test_cli_still_bad_input(tmp_path, small_log_files, which, change, message) -> None:
    joints, wrench = _copy(small_log_files["units"], tmp_path)
    _edit(joints if which == "joints" else wrench, change)
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out)])
    assert result.exit_code == 2, result.output
    errors = result.stderr.splitlines()
    assert len(errors) == 1 and errors[0].startswith("wrenchcal: error: "), result.stderr
    assert re.search(message, errors[0]), errors[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--joint-columns", "rail,left_a"], r"joint columns must name the 6 joints of robot 'medrue' \(q1, q2, q3, q4, q5, q6\) once each"),
        (["--joint-columns", ",".join(RAW_NAMES[:5] + ["elbow"])], r"joints.csv: missing column\(s\): elbow \(columns there: t, gripper_mm, wrist,"),
        (["--min-still-s", "0.2", "--settle-s", "0.5"], "min_still_s must be finite and > settle_s"),
        (["--min-still-s", "10"], r"joints.csv: no still window: q\d at [\d.]+ (deg|mm)/s > max_joint_speed (0.286 deg|1 mm)/s in the stillest 10.0 s"),
        (["--speed-span-s", "0"], r"joints.csv: no still window: q[2-6] at 0\.[56]\d* deg/s > max_joint_speed 0.286 deg/s in the stillest 1.0 s"),
        (["--wrench-min"], "No such option"),
    ],
    ids=["column-count", "unknown-joint-column", "settings", "no-window", "quantisation", "bad-option"],
)
def test_cli_still_bad_arguments(tmp_path, small_log_files, args, message) -> None:
    joints, wrench = small_log_files["raw" if "--joint-columns" in args else "units"]
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert re.search(message, result.stderr), result.stderr
    if args != ["--wrench-min"]:  # click's own usage errors take a few lines
        assert len(lines) == 1 and lines[0].startswith("wrenchcal: error: "), result.stderr
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            StillnessSettings(min_still_s=10.0),
            r"q\d at [\d.e-]+ (deg|mm)/s > max_joint_speed (0.286 deg|1 mm)/s in the stillest 10.0 s; still for at most [34](\.\d+)? s; "
            r"raise --max-speed-(deg|mm)-s or lower --min-still-s$",
        ),
        (  # one count in 10 ms
            StillnessSettings(speed_span_s=0.0),
            r"q[2-6] at 0\.[56]\d* deg/s > max_joint_speed 0.286 deg/s in the stillest 1.0 s; still for at most 0\.\d+ s; raise --max-speed-deg-s or lower --min-still-s$",
        ),
        (StillnessSettings(max_gap_s=0.005), r"a 0.0\d+ s gap between joint samples > max_gap_s 0.005 s in the stillest 1.0 s; never still; raise --max-gap-s$"),
    ],
    ids=["too-long", "quantisation", "gaps"],
)
def test_no_still_window_says_how_close_it_came(log_files, settings, message) -> None:
    joints, wrench = log_files["units"]
    with pytest.raises(InputError, match=r"joints.csv: no still window: ") as info:
        logs_to_recording(joints, wrench, ROBOT, settings=settings)
    assert re.search(message, str(info.value)), str(info.value)


def test_cli_no_still_window_names_the_joint_first_in_one_short_line(tmp_path, small_log_files, monkeypatch) -> None:
    """The joint that moves and its speed against max_joint_speed, then the option to change: all within the 200 characters printed."""
    _copy(small_log_files["units"], tmp_path)
    monkeypatch.chdir(tmp_path)
    cases = [
        (
            ["--min-still-s", "10"],
            r"^joints.csv: no still window: q\d at [\d.]+ (deg|mm)/s > max_joint_speed (0.286 deg|1 mm)/s in the stillest 10.0 s; "
            r"still for at most [34](\.\d+)? s; raise --max-speed-(deg|mm)-s or lower --min-still-s$",
        ),
        (
            ["--max-speed-deg-s", "0.001"],
            r"^joints.csv: no still window: q[2-6] at [\d.]+ deg/s > max_joint_speed 0.001 deg/s in the stillest 1.0 s; "
            r"(never still; raise --max-speed-deg-s or --speed-span-s|still for at most [\d.]+ s; raise --max-speed-deg-s or lower --min-still-s)$",
        ),
        (
            ["--min-samples", "100000"],
            r"^wrench.csv: no still window with at least min_samples 100000 wrench samples in the wrench log: the fullest of 3 has \d+ \([\d.]+ s\); "
            r"lower --min-samples$",
        ),
    ]
    for args, message in cases:
        result = CliRunner().invoke(main, ["still", "--joints", "joints.csv", "--wrench", "wrench.csv", "--out", "rec.csv", *args])
        errors = result.stderr.splitlines()
        assert result.exit_code == 2 and len(errors) == 1, result.stderr
        text = errors[0].removeprefix("wrenchcal: error: ")
        assert len(text) < 200 and re.search(message, text), text


@pytest.mark.parametrize(("low", "at"), [(-math.pi, math.pi), (0.0, 0.0)], ids=["minus-pi-to-pi", "zero-to-two-pi"])
def test_a_wrapped_continuous_joint_is_still_and_averaged_across_the_wrap(tmp_path, valid_q, low, at) -> None:
    """The wrist, logged wrapped into [low, low + 2π), flickers across the wrap in the second hold.

    Its readings jump by 2π there, which is no motion: the hold is a window,
    the mean lies at the wrap in the log's range (not half a turn away), and
    the other joints and the windows are those of the unwrapped log.
    """
    logs = make_logs(valid_q[:3], np.random.default_rng(7), wrench_hz=100.0)
    a, b = logs.holds[1]
    held = (logs.t_joint > a) & (logs.t_joint < b)
    shift = at - float(np.median(logs.q[held, 5])) - 0.5 * JOINT_STEP[5]  # the commonest reading half a count below the wrap
    q = logs.q.copy()
    q[:, 5] = low + np.mod(q[:, 5] + shift - low, 2 * math.pi)
    assert np.ptp(q[held, 5]) > 6.0  # the readings do jump across the wrap
    folder = tmp_path / "wrapped"
    folder.mkdir()
    rec = logs_to_recording(*write_logs(folder, replace(logs, q=q), raw=True), ROBOT, joint_columns=RAW_NAMES)
    plain = logs_to_recording(*write_logs(tmp_path, logs, raw=True), ROBOT, joint_columns=RAW_NAMES)
    assert rec.config_ids == plain.config_ids == ("w000", "w001", "w002")
    np.testing.assert_array_equal(rec.sample_config, plain.sample_config)
    np.testing.assert_array_equal(rec.q[:, :5], plain.q[:, :5])
    turn = np.angle(np.exp(1j * (rec.q[:, 5] - (plain.q[:, 5] + shift))))  # the difference, as an angle in (-π, π]
    np.testing.assert_allclose(turn, 0.0, rtol=0, atol=1e-9)
    assert np.all(np.abs(rec.q[:, 5] - (low + math.pi)) <= math.pi), rec.q[:, 5]  # in the log's own range
    assert abs(np.angle(np.exp(1j * (rec.q[1, 5] - at)))) < JOINT_STEP[5], rec.q[1, 5]  # at the wrap, not half a turn away


@pytest.mark.parametrize(
    ("files", "columns", "message"),
    [
        ("units", list(ROBOT.joints.columns), r"joints.csv: column q1_mm: joint columns are read in metres \(joint q1\), not millimetres; convert it, or give no joint columns"),
        ("raw", [*RAW_NAMES[:5], "wrist_deg"], r"joints.csv: column wrist_deg: joint columns are read in radians \(joint q6\), not degrees; convert it"),
    ],
    ids=["robot-columns", "one-in-degrees"],
)
def test_cli_still_refuses_joint_columns_in_file_units(tmp_path, small_log_files, files, columns, message) -> None:
    """--joint-columns are read in rad and m: a column named in mm or deg is refused, not read as SI (nor converted)."""
    joints, wrench = _copy(small_log_files[files], tmp_path)
    _edit(joints, lambda ls: [ls[0], ls[1].replace(",wrist,", ",wrist_deg,")] + ls[2:])  # gripper_mm, not a joint column, stays
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out), "--joint-columns", ",".join(columns)])
    assert result.exit_code == 2, result.output
    errors = result.stderr.splitlines()
    assert len(errors) == 1 and re.search(message, errors[0]), result.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("spelling", "unit"),
    [("wrist_DEG", "degrees"), ("wrist_degrees", "degrees"), ("wrist_deg_filt", "degrees"), ("wrist.deg", "degrees"), ("wrist_mrad", "milliradians"), ("wrist_cm", "centimetres")],
)
def test_cli_still_refuses_joint_columns_in_any_spelling_of_a_unit(tmp_path, small_log_files, spelling, unit) -> None:
    joints, wrench = _copy(small_log_files["raw"], tmp_path)
    _edit(joints, lambda ls: [ls[0], ls[1].replace(",wrist,", f",{spelling},")] + ls[2:])
    out = tmp_path / "rec.csv"
    result = CliRunner().invoke(main, ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out), "--joint-columns", ",".join([*RAW_NAMES[:5], spelling])])
    assert result.exit_code == 2, result.output
    assert f"column {spelling}: joint columns are read in radians (joint q6), not {unit}" in result.stderr, result.stderr
    assert not out.exists()


@pytest.mark.slow
def test_too_few_wrench_samples(tmp_path, logs, log_files) -> None:
    joints, wrench = _copy(log_files["units"], tmp_path)
    with pytest.raises(
        InputError, match=r"wrench.csv: no still window with at least min_samples 100000 wrench samples in the wrench log: the fullest of 5 has \d+ \([34]\.\d+ s\); lower --min-samples$"
    ):
        logs_to_recording(joints, wrench, ROBOT, settings=StillnessSettings(min_samples=100_000))
    # a wrench log that covers only part of the session: the windows it misses are left out and named
    lines = wrench.read_text().splitlines()
    cut = logs.holds[2][0]
    keep = [lines[0]] + [line for line in lines[1:] if float(line.split(",")[0]) > cut]
    wrench.write_text("\n".join(keep) + "\n")
    rec = logs_to_recording(joints, wrench, ROBOT)
    assert len(rec.config_ids) == len(logs.poses) - 2
    assert sum(c.startswith("left out: still window") for c in rec.comments) == 2


def test_cli_stillness_thresholds_reach_the_recording(tmp_path, small_log_files) -> None:
    """--max-speed-mm-s, --max-speed-deg-s and --min-samples (as bag2csv's) are the thresholds used and written in the header."""
    joints, wrench = small_log_files["units"]
    out = tmp_path / "rec.csv"
    args = ["still", "--joints", str(joints), "--wrench", str(wrench), "--out", str(out)]
    result = CliRunner().invoke(main, [*args, "--max-speed-mm-s", "2", "--max-speed-deg-s", "0.5", "--min-samples", "7"])
    assert result.exit_code == 0, result.output
    stillness = next(c for c in read_recording(out, ROBOT).comments if c.startswith("stillness:"))
    assert f"length {2e-3!r} m/s, angle {math.radians(0.5)!r} rad/s" in stillness and "min_samples 7;" in stillness
    result = CliRunner().invoke(main, [*args, "--max-speed-deg-s", "0.001"])  # below the encoder flicker: never still
    errors = result.stderr.splitlines()
    assert result.exit_code == 2 and len(errors) == 1 and "no still window" in errors[0], result.stderr

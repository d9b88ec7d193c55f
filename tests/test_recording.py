"""Recordings: the recording CSV, stillness detection and ROS bags (ROS 1 and ROS 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from wrenchcal.io import InputError
from wrenchcal.recording import (
    Recording,
    StillnessSettings,
    bag_to_recording,
    read_recording,
    recording_from_still_windows,
    still_windows,
    write_recording,
)
from wrenchcal.robots.base import WRENCH_COLUMNS
from wrenchcal.robots.medrue import MEDRUE_JOINTS, MedRUE

ROBOT = MedRUE()
JOINT_COLUMNS = list(MEDRUE_JOINTS.columns)
HEADER = ["config_id", *JOINT_COLUMNS, *WRENCH_COLUMNS]
NS = 1_000_000_000


def _one_line(exc: BaseException) -> bool:
    return len(str(exc).splitlines()) == 1


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _row(cid: str, joints_file, wrench, t: float | None = None) -> str:
    cells = [cid, *map(repr, map(float, joints_file)), *map(repr, map(float, wrench))]
    if t is not None:
        cells.append(repr(float(t)))
    return ",".join(cells)


# -- the recording CSV -----------------------------------------------------------
def test_read_groups_samples_by_config_and_converts_to_si(tmp_path) -> None:
    a = [120.0, 30.0, 100.0, 31.0, 101.0, -10.0]
    b = [-50.0, 60.0, 95.0, 58.0, 96.0, 45.0]
    lines = [
        "# robot: medrue",
        "# operator: test",
        ",".join([*HEADER, "t_s"]),
        _row("7", a, [1, 2, 3, 0.1, 0.2, 0.3], 0.5),
        _row("pose B", b, [4, 5, 6, 0.4, 0.5, 0.6], 0.25),  # t_s need not increase
        _row("7", a, [1.5, 2, 3, 0.1, 0.2, 0.3], 1.0),
        _row("pose B", b, [4.5, 5, 6, 0.4, 0.5, 0.6], 2.0),
        _row("7", a, [2.0, 2, 3, 0.1, 0.2, 0.3], 3.0),
    ]
    rec = read_recording(_write(tmp_path / "r.csv", "\n".join(lines) + "\n"), ROBOT)
    assert rec.config_ids == ("7", "pose B")
    np.testing.assert_array_equal(rec.q, np.array([a, b]) * MEDRUE_JOINTS.to_si)
    np.testing.assert_array_equal(rec.sample_config, [0, 1, 0, 1, 0])
    np.testing.assert_array_equal(rec.counts, [3, 2])
    np.testing.assert_array_equal(rec.samples_of(0)[:, 0], [1.0, 1.5, 2.0])
    np.testing.assert_allclose(rec.mean_wrench[0], [1.5, 2, 3, 0.1, 0.2, 0.3], rtol=1e-15)
    np.testing.assert_array_equal(rec.t, [0.5, 0.25, 1.0, 2.0, 3.0])
    assert rec.comments == ("robot: medrue", "operator: test")
    assert rec.q.shape == (2, 6) and rec.wrench.shape == (5, 6)


def test_one_averaged_row_per_config_and_no_time_column(tmp_path) -> None:
    lines = [",".join(HEADER), _row("1", [0, 10, 100, 10, 100, 0], [0, 0, -3.58, 0, 0, 0]), _row("2", [5, 20, 90, 20, 90, 5], [0, 1, -3.4, 0, 0, 0])]
    rec = read_recording(_write(tmp_path / "r.csv", "\n".join(lines)), ROBOT)
    assert rec.t is None and rec.config_ids == ("1", "2")
    np.testing.assert_array_equal(rec.counts, [1, 1])
    np.testing.assert_array_equal(rec.mean_wrench, rec.wrench)


def test_joints_within_tolerance_are_averaged_in_file_units(tmp_path) -> None:
    lines = [",".join(HEADER), _row("a", [1.0, 2, 3, 4, 5, 6], [0] * 6), _row("a", [1.0 + 4e-7, 2, 3, 4, 5, 6], [0] * 6)]
    rec = read_recording(_write(tmp_path / "r.csv", "\n".join(lines)), ROBOT)
    assert rec.q[0, 0] == pytest.approx((1.0 + 2e-7) * 1e-3, rel=1e-15)
    with pytest.raises(InputError, match=r"config_id 'a': line 3 column q1_mm .* line 2 .*joint_tolerance 1e-07"):
        read_recording(tmp_path / "r.csv", ROBOT, joint_tolerance=1e-7)
    with pytest.raises(ValueError, match="joint_tolerance"):
        read_recording(tmp_path / "r.csv", ROBOT, joint_tolerance=-1.0)


def test_conflict_names_the_true_lines_around_blank_lines(tmp_path) -> None:
    lines = ["# c", "", ",".join(HEADER), _row("x", [0, 1, 2, 3, 4, 5], [0] * 6), "", _row("y", [0] * 6, [0] * 6), _row("x", [0, 1, 2.5, 3, 4, 5], [0] * 6)]
    with pytest.raises(InputError, match=r"config_id 'x': line 7 column q3_deg = 2.5 differs from line 4 \(2.0\)") as info:
        read_recording(_write(tmp_path / "r.csv", "\n".join(lines)), ROBOT)
    assert _one_line(info.value)


_GOOD = _row("c1", [1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty file"),
        ("# only a comment\n\n", "empty file"),
        (",".join(HEADER) + "\n", "no data rows"),
        (",".join(HEADER[:-1]) + "\n" + _GOOD.rsplit(",", 1)[0], "missing column.*Tz_Nm"),
        (",".join([*HEADER, "temperature_C"]) + "\n" + _GOOD + ",20", "unknown column.*temperature_C"),
        (",".join(HEADER).replace("q1_mm", "q1_m") + "\n" + _GOOD, "column q1_m: wrenchcal expects q1_mm \\(millimetres\\)"),
        (",".join(HEADER).replace("q2_deg", "q2_rad") + "\n" + _GOOD, "column q2_rad: wrenchcal expects q2_deg \\(degrees\\)"),
        (",".join(HEADER).replace("Fx_N", "Fx_kN") + "\n" + _GOOD, "column Fx_kN: wrenchcal expects Fx_N \\(newtons\\)"),
        (",".join(HEADER).replace("Tx_Nm", "Tx_Nmm") + "\n" + _GOOD, "column Tx_Nmm: wrenchcal expects Tx_Nm \\(newton-metres\\)"),
        (",".join([*HEADER, "t_ms"]) + "\n" + _GOOD + ",1", "column t_ms: wrenchcal expects t_s \\(seconds\\)"),
        (",".join(HEADER).replace("q6_deg", "q6") + "\n" + _GOOD, "column q6: wrenchcal expects q6_deg"),
        (",".join(HEADER) + "\n" + _GOOD + "\n" + _GOOD.replace(",1.0,", ",nan,", 1), "line 3: column q1_mm: not a finite number: 'nan'"),
        (",".join(HEADER) + "\n" + _GOOD[:-3] + "inf", "line 2: column Tz_Nm: not a finite number: 'inf'"),
        (",".join(HEADER) + "\n" + _GOOD.replace(",3.0,", ",three,", 1), "line 2: column q3_deg: not a number: 'three'"),
        (",".join(HEADER) + "\n" + _GOOD.replace(",3.0,", ",,", 1), "line 2: column q3_deg: not a number: ''"),
        (",".join([*HEADER, "t_s"]) + "\n" + _GOOD + ",1e400", "line 2: column t_s: not a finite number"),
        (",".join(HEADER) + "\n" + _GOOD + "\n" + _GOOD.replace("c1", " ", 1), "line 3: column config_id: empty configuration label"),
        (",".join(HEADER) + "\n" + _GOOD + ",7", "line 2: 14 cells, expected 13"),
        (",".join(HEADER) + "\n" + "x" * 200_000 + "," + _GOOD, "line 2: not CSV: field larger than field limit"),
    ],
)
def test_bad_files_raise_one_line_input_errors(tmp_path, text, message) -> None:
    with pytest.raises(InputError, match=message) as info:
        read_recording(_write(tmp_path / "bad.csv", text), ROBOT)
    assert _one_line(info.value)


def test_missing_and_undecodable_files(tmp_path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_recording(tmp_path / "absent.csv", ROBOT)
    (tmp_path / "latin1.csv").write_bytes(b"config_id,q1_mm\xe9\n")
    with pytest.raises(InputError, match="cannot read") as info:
        read_recording(tmp_path / "latin1.csv", ROBOT)
    assert _one_line(info.value)


def _random_file(path: Path, rng: np.random.Generator, with_time: bool) -> None:
    n, per = 5, 3
    joints = rng.uniform(-200, 200, (n, 6)) * 10.0 ** rng.integers(-3, 2, (n, 6))
    lines = ["# random", ",".join([*HEADER, "t_s"] if with_time else HEADER)]
    for k in rng.permutation(np.repeat(np.arange(n), per)):
        wrench = rng.normal(size=6) * 10.0 ** rng.integers(-6, 3, 6)
        lines.append(_row(f"c{k}", joints[k], wrench, rng.uniform(0, 100) if with_time else None))
    _write(path, "\n".join(lines) + "\n")


@pytest.mark.parametrize("with_time", [True, False])
def test_round_trip_is_exact(tmp_path, with_time) -> None:
    _random_file(tmp_path / "in.csv", np.random.default_rng(3), with_time)
    first = read_recording(tmp_path / "in.csv", ROBOT)
    write_recording(tmp_path / "out.csv", first, ROBOT, comments=["written back"])
    again = read_recording(tmp_path / "out.csv", ROBOT)
    assert again.config_ids == first.config_ids
    np.testing.assert_array_equal(again.q, first.q)
    np.testing.assert_array_equal(again.sample_config, first.sample_config)
    np.testing.assert_array_equal(again.wrench, first.wrench)
    assert (again.t is None) == (not with_time)
    if with_time:
        np.testing.assert_array_equal(again.t, first.t)
    assert again.comments == ("random", "written back")
    assert (tmp_path / "out.csv").read_text().splitlines()[2].split(",")[:2] == ["config_id", "q1_mm"]


def test_round_trip_of_si_joints_settles_after_one_write(tmp_path) -> None:
    rng = np.random.default_rng(8)
    rec = Recording(("a", "b"), rng.uniform(-2, 2, (2, 6)), np.array([0, 1, 1]), rng.normal(size=(3, 6)))
    write_recording(tmp_path / "1.csv", rec, ROBOT)
    once = read_recording(tmp_path / "1.csv", ROBOT)
    np.testing.assert_allclose(once.q, rec.q, rtol=4e-16, atol=0)
    write_recording(tmp_path / "2.csv", once, ROBOT)
    np.testing.assert_array_equal(read_recording(tmp_path / "2.csv", ROBOT).q, once.q)


def test_write_refuses_other_robots_and_multiline_comments(tmp_path) -> None:
    rec = Recording(("a",), np.zeros((1, 5)), np.array([0]), np.zeros((1, 6)))
    with pytest.raises(ValueError, match="5 joints"):
        write_recording(tmp_path / "x.csv", rec, ROBOT)
    rec6 = Recording(("a",), np.zeros((1, 6)), np.array([0]), np.zeros((1, 6)))
    with pytest.raises(ValueError, match="line breaks"):
        write_recording(tmp_path / "x.csv", rec6, ROBOT, comments=["two\nlines"])
    assert not (tmp_path / "x.csv").exists()


# -- the Recording dataclass ---------------------------------------------------
def _recording_kwargs() -> dict:
    return dict(config_ids=("a", "b"), q=np.zeros((2, 6)), sample_config=np.array([0, 1, 1]), wrench=np.zeros((3, 6)), t=None, comments=())


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(config_ids=("a", "a")), "distinct"),
        (dict(config_ids=("a", " b")), "surrounding whitespace"),
        (dict(config_ids=("a", "")), "non-empty"),
        (dict(config_ids=("a", "b\nc")), "one-line"),
        (dict(q=np.zeros((3, 6))), "q must be"),
        (dict(q=np.full((2, 6), np.nan)), "q must be"),
        (dict(sample_config=np.array([0, 2, 1])), "index the 2"),
        (dict(sample_config=np.array([0, 0, 0])), "at least one sample"),
        (dict(sample_config=np.array([0.0, 1.0, 1.0])), "integer"),
        (dict(wrench=np.zeros((3, 3))), "wrench must be"),
        (dict(t=np.zeros(2)), "t must be"),
        (dict(comments=("a\rb",)), "comments"),
    ],
)
def test_recording_checks_its_fields(change, message) -> None:
    with pytest.raises(ValueError, match=message):
        Recording(**{**_recording_kwargs(), **change})


def test_recording_is_read_only_and_indexes_samples() -> None:
    rec = Recording(**{**_recording_kwargs(), "wrench": np.arange(18.0).reshape(3, 6), "config_ids": ["a", "b"]})
    assert rec.config_ids == ("a", "b")
    with pytest.raises(ValueError):
        rec.wrench[0, 0] = 1.0
    np.testing.assert_array_equal(rec.samples_of(1), np.arange(6.0, 18.0).reshape(2, 6))
    with pytest.raises(IndexError):
        rec.samples_of(2)


# -- property-based: the reader only ever raises InputError ---------------------
def _check_read(path: Path) -> None:
    try:
        rec = read_recording(path, ROBOT)
    except InputError as exc:
        assert _one_line(exc)
    else:
        assert np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.wrench))
        assert rec.counts.sum() == rec.wrench.shape[0] and rec.q.shape == (len(rec.config_ids), 6)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=300))
def test_arbitrary_text_raises_only_input_error(tmp_path, text) -> None:
    _check_read(_write(tmp_path / "fuzz.csv", text))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_arbitrary_bytes_raise_only_input_error(tmp_path, data) -> None:
    (tmp_path / "fuzz.csv").write_bytes(data)
    _check_read(tmp_path / "fuzz.csv")


_NUMBERS = st.floats(allow_nan=False, allow_infinity=False).map(repr)
_BAD_CELLS = st.one_of(
    st.sampled_from(["", " ", "nan", "NaN", "inf", "-inf", "1e400", "-1e999", "abc", "1,5", '"', "#", "0x10", "1_0", "   2.5 ", "1e308", "-1.7976931348623157e308"]),
    st.integers(-10**30, 10**30).map(str),
    st.text(max_size=5),
)
_IDS = st.one_of(st.sampled_from(["a", "b", "1", "01", "a b", '"q"', " b ", "", " "]), st.text(max_size=4))
_NAMES = st.sampled_from([*HEADER, "t_s", "q2_rad", "q1_m", "Fx_kN", "t", "config", "extra", ""])


@st.composite
def _near_valid_tables(draw) -> str:
    """A recording CSV with now and then one damage: a header name, a cell, a missing or extra cell."""
    header = list(HEADER) + (["t_s"] if draw(st.booleans()) else [])
    if draw(st.integers(0, 4)) == 0:
        header[draw(st.integers(0, len(header) - 1))] = draw(_NAMES)
    poses = [[draw(_NUMBERS) for _ in JOINT_COLUMNS] for _ in range(2)]
    rows = []
    for _ in range(draw(st.integers(0, 6))):
        pose = draw(st.integers(0, 1))
        cells = [draw(_IDS) if draw(st.integers(0, 5)) == 0 else f"c{pose}", *poses[pose], *(draw(_NUMBERS) for _ in range(len(header) - 7))]
        damage = draw(st.integers(0, 9))
        if damage == 0:
            cells[draw(st.integers(1, len(cells) - 1))] = draw(_BAD_CELLS)
        elif damage == 1:
            cells = cells[:-1] if draw(st.booleans()) else [*cells, draw(_NUMBERS)]
        rows.append(",".join(cells))
    comments = ["# " + draw(st.text(max_size=10)) for _ in range(draw(st.integers(0, 2)))]
    blank = [""] if draw(st.booleans()) else []
    return "\n".join([*comments, ",".join(header), *blank, *rows])


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_near_valid_tables())
def test_near_valid_tables_raise_only_input_error(tmp_path, text) -> None:
    _check_read(_write(tmp_path / "fuzz.csv", text))


# -- stillness --------------------------------------------------------------------
def test_still_windows_on_arrays() -> None:
    t = np.arange(1000) / 100.0
    q = np.zeros((t.size, 6))
    moving = (t > 3.0) & (t < 4.0)
    q[moving, 2] = 0.1 * (t[moving] - 3.0)  # 0.1 rad/s from 3 s to 4 s
    q[t >= 4.0, 2] = 0.1
    s = StillnessSettings(min_still_s=1.0, settle_s=0.25)
    w = still_windows(t, q, MEDRUE_JOINTS, s)
    np.testing.assert_allclose(w, [[0.25, 3.0], [4.0 + 0.25, t[-1]]], atol=1e-12)
    q[700, 0] = np.nan  # a sample without a position breaks the window around it
    w = still_windows(t, q, MEDRUE_JOINTS, s)
    np.testing.assert_allclose(w, [[0.25, 3.0], [4.25, t[699]], [t[701] + 0.25, t[-1]]], atol=1e-12)
    velocity = np.zeros_like(q)
    velocity[150, 1] = 0.01  # reported motion at one sample, above 5 mrad/s
    w = still_windows(t, np.nan_to_num(q), MEDRUE_JOINTS, s, velocity=velocity)
    np.testing.assert_allclose(w[:2], [[0.25, t[149]], [t[151] + 0.25, 3.0]], atol=1e-12)
    assert still_windows(t[:1], q[:1], MEDRUE_JOINTS, s).shape == (0, 2)


def test_a_wrapped_log_rounded_past_pi_gives_means_in_its_range() -> None:
    """q6 flickers across ±π in a log written with six decimals (3.141593 > π): still, and its mean in (-π, π]."""
    t = np.arange(300) / 100.0
    q = np.zeros((t.size, 6))
    q[:, 5] = np.where(np.arange(t.size) % 4 == 3, -3.141593, 3.141593)  # mostly just above π
    rec = recording_from_still_windows(t, q, t, np.zeros((t.size, 6)), joints=MEDRUE_JOINTS, joint_source=("j.csv", ""), wrench_source=("w.csv", ""))
    assert rec.config_ids == ("w000",)
    assert -math.pi < rec.q[0, 5] <= math.pi and abs(abs(rec.q[0, 5]) - math.pi) < 1e-6, rec.q[0, 5]


def test_a_joint_beyond_pi_is_never_unwrapped() -> None:
    """A ±360° joint held at -90°, then (after a logging gap) at +200°: the log is not wrapped, the second mean is 200°."""
    t = np.concatenate([np.arange(200) / 100.0, 5.0 + np.arange(200) / 100.0])
    q = np.zeros((t.size, 6))
    q[:, 1] = np.where(t < 3.0, -math.pi / 2, math.radians(200.0))
    rec = recording_from_still_windows(t, q, t, np.zeros((t.size, 6)), joints=MEDRUE_JOINTS, joint_source=("j.csv", ""), wrench_source=("w.csv", ""))
    np.testing.assert_allclose(rec.q[:, 1], [-math.pi / 2, math.radians(200.0)], rtol=0, atol=1e-12)


def test_no_still_window_messages_on_arrays() -> None:
    """Each cause first, then what to change: a joint without positions, samples shorter than min_still_s, windows without wrench samples."""
    t = np.arange(300) / 100.0
    q = np.zeros((t.size, 6))
    wrench = np.zeros((t.size, 6))
    cut = dict(joints=MEDRUE_JOINTS, joint_source=("j.csv", ""), wrench_source=("w.csv", "in the wrench log"))
    q[::50, 3] = np.nan
    with pytest.raises(InputError, match=r"^j.csv: no still window: q4 speed unknown \(a position or velocity not finite\) in the stillest 1.0 s; still for at most 0.4\d* s$"):
        recording_from_still_windows(t, q, t, wrench, **cut)
    with pytest.raises(InputError, match=r"^j.csv: no still window: the joint samples last only 0.5 s < min_still_s 1.0 s; lower --min-still-s$"):
        recording_from_still_windows(t[:51], np.zeros((51, 6)), t, wrench, **cut)
    clocks = r"none of the 1 holds any; wrench t = 10–12.99, joints t = 0–2.99 s \(one clock\?\)$"
    with pytest.raises(InputError, match=r"^w.csv: no still window with at least min_samples 10 wrench samples in the wrench log: " + clocks):
        recording_from_still_windows(t, np.zeros_like(q), t + 10.0, wrench, **cut)


def test_still_windows_checks_its_arrays() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        still_windows(np.array([0.0, 0.0]), np.zeros((2, 6)), MEDRUE_JOINTS)
    with pytest.raises(ValueError, match="shape"):
        still_windows(np.arange(3.0), np.zeros((3, 5)), MEDRUE_JOINTS)
    with pytest.raises(ValueError, match="velocity"):
        still_windows(np.arange(3.0), np.zeros((3, 6)), MEDRUE_JOINTS, velocity=np.zeros((2, 6)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(max_joint_speed={"length": 0.0, "angle": 1.0}), "max_joint_speed"),
        (dict(max_joint_speed={"length": 1.0, "angle": math.inf}), "max_joint_speed"),
        (dict(max_joint_speed={"length": True, "angle": 1.0}), "max_joint_speed"),
        (dict(settle_s=-1.0), "settle_s"),
        (dict(min_still_s=0.5, settle_s=0.5), "min_still_s"),
        (dict(min_samples=0), "min_samples"),
        (dict(min_samples=2.0), "min_samples"),
    ],
)
def test_stillness_settings_are_checked(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        StillnessSettings(**kwargs)


def test_speed_limits_need_every_joint_kind() -> None:
    s = StillnessSettings(max_joint_speed={"angle": 0.01})
    with pytest.raises(ValueError, match="'length' \\(joint q1\\)"):
        s.speed_limits(MEDRUE_JOINTS)
    np.testing.assert_array_equal(StillnessSettings().speed_limits(MEDRUE_JOINTS), [1e-3] + [5e-3] * 5)
    with pytest.raises(TypeError):
        StillnessSettings().max_joint_speed["angle"] = 1.0  # type: ignore[index]


# -- ROS bags ---------------------------------------------------------------------
@dataclass
class Bag:
    """Messages of a synthetic bag: JointState (stamp ns, names, positions, velocities) and WrenchStamped."""

    joints: list[tuple[int, list[str], np.ndarray, np.ndarray]] = field(default_factory=list)
    wrenches: list[tuple[int, np.ndarray]] = field(default_factory=list)
    joint_topic: str = "/joint_states"
    wrench_topic: str = "/ft_sensor/wrench"
    extra_topics: tuple[str, ...] = ()


def write_bag(path: Path, bag: Bag, ros: int, storage: StoragePlugin = StoragePlugin.SQLITE3) -> Path:
    """Write ``bag`` as a real ROS 1 (``ros=1``, ``path`` ends in .bag) or ROS 2 bag with rosbags' writers."""
    store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    types = store.types
    serialize = store.serialize_ros1 if ros == 1 else store.serialize_cdr

    def header(stamp: int, frame: str, seq: int) -> object:
        time = types["builtin_interfaces/msg/Time"](sec=stamp // NS, nanosec=stamp % NS)
        extra = {"seq": seq} if ros == 1 else {}
        return types["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)

    writer = Writer1(path) if ros == 1 else Writer2(path, version=9, storage_plugin=storage)
    with writer:
        kw = dict(typestore=store)
        joint_conn = writer.add_connection(bag.joint_topic, "sensor_msgs/msg/JointState", **kw)
        wrench_conn = writer.add_connection(bag.wrench_topic, "geometry_msgs/msg/WrenchStamped", **kw)
        for topic in bag.extra_topics:
            writer.add_connection(topic, "std_msgs/msg/String", **kw)
        vector = types["geometry_msgs/msg/Vector3"]
        messages = []
        for seq, (stamp, names, position, velocity) in enumerate(bag.joints):
            msg = types["sensor_msgs/msg/JointState"](
                header=header(stamp, "", seq), name=names, position=np.asarray(position, float), velocity=np.asarray(velocity, float), effort=np.array([], float)
            )
            messages.append((stamp, joint_conn, serialize(msg, "sensor_msgs/msg/JointState")))
        for seq, (stamp, w) in enumerate(bag.wrenches):
            wrench = types["geometry_msgs/msg/Wrench"](force=vector(x=w[0], y=w[1], z=w[2]), torque=vector(x=w[3], y=w[4], z=w[5]))
            msg = types["geometry_msgs/msg/WrenchStamped"](header=header(stamp, "ft_sensor", seq), wrench=wrench)
            messages.append((stamp, wrench_conn, serialize(msg, "geometry_msgs/msg/WrenchStamped")))
        for stamp, conn, data in sorted(messages, key=lambda m: m[0]):
            writer.write(conn, stamp + 3_000_000, data)  # received 3 ms after the stamp
    return path


T0 = 1_700_000_000 * NS + 120_000_000  # header stamps start here (ns)
JOINT_DT = 10_000_000  # 100 Hz
WRENCH_DT = 5_000_000  # 200 Hz, half a period after the joint stamps
#: ROS names of the MedRUE joints in the bags with their own names, plus one the robot lacks.
ROS_NAMES = ["rail", "left_a", "left_c", "right_a", "right_c", "wrist"]


@dataclass(frozen=True)
class Trajectory:
    """Holds of ``poses`` (SI) for ``holds`` seconds, joined by linear moves of ``move_s``.

    The move after the second hold stops halfway for ``pause_s`` (shorter than
    ``min_still_s``: no window).
    """

    poses: np.ndarray
    holds: tuple[float, ...]
    move_s: float = 1.0
    pause_s: float = 0.5

    def knots(self) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
        """Knot times (s), joints at the knots (SI), and the ``(start, end)`` of each hold (s)."""
        t, times, values, spans = 0.0, [0.0], [self.poses[0]], []
        for k, hold in enumerate(self.holds):
            spans.append((t, t + hold))
            t += hold
            times.append(t)
            values.append(self.poses[k])
            if k + 1 == len(self.holds):
                break
            if k == 1:
                middle = 0.5 * (self.poses[k] + self.poses[k + 1])
                for step, value in ((self.move_s / 2, middle), (self.pause_s, middle), (self.move_s / 2, self.poses[k + 1])):
                    t += step
                    times.append(t)
                    values.append(value)
            else:
                t += self.move_s
                times.append(t)
                values.append(self.poses[k + 1])
        return np.array(times), np.array(values), spans


def make_bag(traj: Trajectory, rng: np.random.Generator, names: list[str], with_velocity: bool, moving_wrench: float = 100.0) -> tuple[Bag, np.ndarray]:
    """JointState at 100 Hz, WrenchStamped at 200 Hz (noisy wrench of each pose while it holds)."""
    times, values, spans = traj.knots()
    n_joint = int(round(times[-1] * 1e9 / JOINT_DT)) + 1
    bag = Bag()
    extra = "gripper"
    order = [3, 0, 5, 1, 4, 2]  # names in the message in another order than the robot's, plus a joint it lacks
    for k in range(n_joint):
        t = k * JOINT_DT / 1e9
        q = np.array([np.interp(t, times, values[:, j]) for j in range(6)])
        if with_velocity:
            seg = np.searchsorted(times, t, side="right") - 1
            inside = 0 <= seg < len(times) - 1 and times[seg] + 1e-9 < t < times[seg + 1] - 1e-9
            v = (values[seg + 1] - values[seg]) / (times[seg + 1] - times[seg]) if inside else np.zeros(6)
        bag.joints.append(
            (T0 + k * JOINT_DT, [names[i] for i in order] + [extra], np.append(q[order], 0.02), np.append(v[order], 0.0) if with_velocity else np.array([]))
        )
        if k % 10 == 5:  # a second publisher on the topic with only the gripper
            bag.joints.append((T0 + k * JOINT_DT + 1_000_000, [extra], np.array([0.02]), np.array([])))
    wrench_true = ROBOT.forward(traj.poses).wrench
    n_wrench = int(round(times[-1] * 1e9 / WRENCH_DT))
    for j in range(n_wrench):
        stamp = T0 + WRENCH_DT // 2 + j * WRENCH_DT
        t = (stamp - T0) / 1e9
        holding = [k for k, (a, b) in enumerate(spans) if a <= t <= b]
        base = wrench_true[holding[0]] if holding else np.full(6, moving_wrench)
        bag.wrenches.append((stamp, base + rng.normal(0.0, [0.05, 0.05, 0.05, 0.002, 0.002, 0.002])))
    return bag, wrench_true


@pytest.fixture(scope="module")
def trajectory(valid_q) -> Trajectory:
    poses = valid_q[:4]
    traj = Trajectory(poses=poses, holds=(2.0, 2.5, 1.5, 3.0))
    speeds = np.abs(np.diff(poses, axis=0)) / (traj.move_s / 2)
    assert np.all(np.max(speeds / StillnessSettings().speed_limits(MEDRUE_JOINTS), axis=1) > 10), "moves must be clearly moving"
    return traj


def _expected_samples(traj: Trajectory, s: StillnessSettings) -> list[int]:
    """Wrench samples (every 5 ms, 2.5 ms after a joint stamp) inside [start + settle, end] of each hold."""
    return [int(round((b - a - s.settle_s) / (WRENCH_DT * 1e-9))) for a, b in traj.knots()[2]]


def _check_recording(rec: Recording, bag: Bag, traj: Trajectory, wrench_true: np.ndarray, s: StillnessSettings) -> None:
    assert rec.config_ids == ("w000", "w001", "w002", "w003")  # the 0.5 s pause is no window
    np.testing.assert_allclose(rec.q, traj.poses, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.counts, _expected_samples(traj, s))
    by_stamp = {stamp: w for stamp, w in bag.wrenches}
    stamps = np.round(rec.t * 1e9).astype(np.int64) + T0
    np.testing.assert_array_equal(rec.wrench, np.array([by_stamp[int(st_)] for st_ in stamps]))
    for k, (a, b) in enumerate(traj.knots()[2]):
        t_k = rec.t[rec.sample_config == k]
        assert a + s.settle_s < t_k.min() and t_k.max() < b
        np.testing.assert_allclose(rec.samples_of(k).mean(axis=0), wrench_true[k], atol=0.02)


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=["db3", "mcap"])
def test_ros2_bag_with_its_own_joint_names_and_velocities(tmp_path, trajectory, storage) -> None:
    bag, wrench_true = make_bag(trajectory, np.random.default_rng(1), ROS_NAMES, with_velocity=True)
    path = write_bag(tmp_path / "run_ros2", bag, ros=2, storage=storage)
    s = StillnessSettings()
    rec = bag_to_recording(path, ROBOT, joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic, joint_names=ROS_NAMES, settings=s)
    _check_recording(rec, bag, trajectory, wrench_true, s)
    assert any("reported velocities" in c for c in rec.comments) and any("'ft_sensor'" in c for c in rec.comments)
    storage_file = next(path.glob("*.mcap" if storage == StoragePlugin.MCAP else "*.db3"))  # read without metadata.yaml
    again = bag_to_recording(storage_file, ROBOT, joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic, joint_names=ROS_NAMES, settings=s)
    np.testing.assert_array_equal(again.wrench, rec.wrench)


def test_ros1_bag_with_default_names_and_positions_only(tmp_path, trajectory) -> None:
    bag, wrench_true = make_bag(trajectory, np.random.default_rng(2), list(ROBOT.joints.names), with_velocity=False)
    path = write_bag(tmp_path / "run.bag", bag, ros=1)
    s = StillnessSettings(settle_s=0.3, min_still_s=1.2, min_samples=50)
    rec = bag_to_recording(path, ROBOT, joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic, settings=s)
    _check_recording(rec, bag, trajectory, wrench_true, s)
    assert any("speed from positions" in c for c in rec.comments)
    # the recording survives the CSV
    write_recording(tmp_path / "run.csv", rec, ROBOT)
    back = read_recording(tmp_path / "run.csv", ROBOT)
    np.testing.assert_allclose(back.q, rec.q, rtol=4e-16, atol=0)
    np.testing.assert_array_equal(back.wrench, rec.wrench)
    np.testing.assert_array_equal(back.t, rec.t)
    assert back.comments == rec.comments


def test_few_samples_and_non_finite_wrenches_are_left_out(tmp_path, trajectory) -> None:
    bag, _ = make_bag(trajectory, np.random.default_rng(3), list(ROBOT.joints.names), with_velocity=False)
    a, b = trajectory.knots()[2][1]
    nan_at = [i for i, (stamp, _) in enumerate(bag.wrenches) if a + 1.0 < (stamp - T0) * 1e-9 < b][:3]
    for i in nan_at:
        bag.wrenches[i] = (bag.wrenches[i][0], np.full(6, np.nan))
    path = write_bag(tmp_path / "run.bag", bag, ros=1)
    s = StillnessSettings(min_samples=450)  # only the 3 s hold has that many samples (500)
    rec = bag_to_recording(path, ROBOT, joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic, settings=s)
    assert rec.config_ids == ("w000",)
    np.testing.assert_allclose(rec.q, trajectory.poses[3:], atol=1e-12)
    assert sum("left out: still window" in c for c in rec.comments) == 3
    assert any("3 with non-finite values left out" in c for c in rec.comments)
    rec = bag_to_recording(path, ROBOT, joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic)
    np.testing.assert_array_equal(rec.counts, np.array(_expected_samples(trajectory, StillnessSettings())) - [0, 3, 0, 0])


def test_unknown_velocities_fall_back_to_the_positions(tmp_path, trajectory) -> None:
    """A NaN velocity is unknown: that sample and joint take the speed from the positions, as a message without velocities does."""
    t = np.arange(800) / 100.0
    q = np.zeros((t.size, 6))
    q[(t > 3.0) & (t < 4.0), 2] = 0.5  # moving
    s = StillnessSettings()
    positions_only = still_windows(t, q, MEDRUE_JOINTS, s)
    assert len(positions_only) == 2
    np.testing.assert_array_equal(still_windows(t, q, MEDRUE_JOINTS, s, velocity=np.full_like(q, np.nan)), positions_only)
    velocity = np.zeros_like(q)
    velocity[100:200, 3] = np.nan
    velocity[550, 1] = 0.01  # reported motion at one sample, above 5 mrad/s: splits the second window
    w = still_windows(t, q, MEDRUE_JOINTS, s, velocity=velocity)
    np.testing.assert_allclose(w, [positions_only[0], [positions_only[1, 0], t[549]], [t[551] + s.settle_s, t[-1]]], atol=1e-12)
    # bags: NaN velocities in every message, or none in some messages and NaN for a joint in others
    bag, wrench_true = make_bag(trajectory, np.random.default_rng(5), list(ROBOT.joints.names), with_velocity=True)
    reference, _ = make_bag(trajectory, np.random.default_rng(5), list(ROBOT.joints.names), with_velocity=False)
    topics = dict(joint_topic=bag.joint_topic, wrench_topic=bag.wrench_topic)
    expected = bag_to_recording(write_bag(tmp_path / "positions.bag", reference, ros=1), ROBOT, **topics)
    full = [k for k, (_, names, _, _) in enumerate(bag.joints) if len(names) > 1]
    all_nan = replace(bag, joints=list(bag.joints))
    mixed = replace(bag, joints=list(bag.joints))
    for n, k in enumerate(full):
        stamp, names, position, v = bag.joints[k]
        all_nan.joints[k] = (stamp, names, position, np.full_like(v, np.nan))
        mixed.joints[k] = (stamp, names, position, np.array([]) if n % 3 == 0 else np.where(np.arange(v.size) == 2, np.nan, v))
    rec = bag_to_recording(write_bag(tmp_path / "nan.bag", all_nan, ros=1), ROBOT, **topics)
    np.testing.assert_array_equal(rec.q, expected.q)
    np.testing.assert_array_equal(rec.wrench, expected.wrench)
    assert any(c.endswith("; speed from positions") for c in rec.comments)
    rec = bag_to_recording(write_bag(tmp_path / "mixed", mixed, ros=2), ROBOT, **topics)
    _check_recording(rec, mixed, trajectory, wrench_true, StillnessSettings())
    assert any("reported velocities" in c for c in rec.comments)


@pytest.fixture(scope="module")
def small_bag_path(tmp_path_factory, trajectory) -> Path:
    bag, _ = make_bag(trajectory, np.random.default_rng(4), list(ROBOT.joints.names), with_velocity=False)
    bag.extra_topics = ("/rosout",)
    return write_bag(tmp_path_factory.mktemp("bags") / "ok_ros2", bag, ros=2)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            dict(joint_topic="/joints"),
            r"no topic '/joints'; the bag has: /ft_sensor/wrench \(geometry_msgs/msg/WrenchStamped\), "
            r"/joint_states \(sensor_msgs/msg/JointState\), /rosout \(std_msgs/msg/String\)",
        ),
        (dict(wrench_topic="/joint_states"), "topic /joint_states carries sensor_msgs/msg/JointState, expected geometry_msgs/msg/WrenchStamped"),
        (dict(joint_topic="/ft_sensor/wrench"), "topic /ft_sensor/wrench carries geometry_msgs/msg/WrenchStamped, expected sensor_msgs/msg/JointState"),
        (dict(wrench_topic="/rosout"), "topic /rosout carries std_msgs/msg/String"),
        (
            dict(joint_names=["q1", "q2", "q3", "q4", "q5", "elbow"]),
            r"joint name\(s\) elbow not in the JointState messages with positions \(names there: gripper, q1,",
        ),
        (
            dict(settings=StillnessSettings(min_still_s=3.5)),
            r"ok_ros2: no still window on topic /joint_states: q\d at [\d.]+ (deg|mm)/s > max_joint_speed (0.286 deg|1 mm)/s in the stillest 3.5 s; "
            r"still for at most 3 s; raise --max-speed-(deg|mm)-s or lower --min-still-s$",
        ),
        (
            dict(settings=StillnessSettings(min_samples=10_000)),
            r"ok_ros2: no still window with at least min_samples 10000 wrench samples on topic /ft_sensor/wrench: the fullest of 4 has 500 \(2.5 s\); lower --min-samples$",
        ),
    ],
    ids=["missing-topic", "wrench-type", "joint-type", "other-type", "joint-name", "no-window", "few-samples"],
)
def test_bag_errors_name_the_problem(small_bag_path, kwargs, message) -> None:
    args = {"joint_topic": "/joint_states", "wrench_topic": "/ft_sensor/wrench", **kwargs}
    with pytest.raises(InputError, match=message) as info:
        bag_to_recording(small_bag_path, ROBOT, **args)
    assert _one_line(info.value)


def test_unreadable_bags(tmp_path) -> None:
    args = dict(joint_topic="/joint_states", wrench_topic="/wrench")
    with pytest.raises(InputError, match="no such bag file or folder"):
        bag_to_recording(tmp_path / "absent.bag", ROBOT, **args)
    for bad in (_write(tmp_path / "text.bag", "not a bag\n"), _write(tmp_path / "text.mcap", "not a bag\n"), _write(tmp_path / "x.csv", "a,b\n")):
        with pytest.raises(InputError, match="cannot read the bag") as info:
            bag_to_recording(bad, ROBOT, **args)
        assert _one_line(info.value)
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError, match="cannot read the bag.*metadata"):
        bag_to_recording(tmp_path / "folder", ROBOT, **args)
    with pytest.raises(ValueError, match="joint_names"):
        bag_to_recording(tmp_path / "folder", ROBOT, joint_names=["q1"], **args)


def _tiny_bag(joints, wrenches=((T0, np.zeros(6)),)) -> Bag:
    return Bag(joints=list(joints), wrenches=list(wrenches))


NAMES = list(MEDRUE_JOINTS.names)


@pytest.mark.parametrize(
    ("bag", "message"),
    [
        (_tiny_bag([]), "topic /joint_states has no messages"),
        (_tiny_bag([(T0, NAMES, np.zeros(5), np.array([]))]), "a JointState message has 6 names and 5 positions"),
        (_tiny_bag([(T0, NAMES, np.array([]), np.zeros(6))]), r"joint name\(s\) q1, .* not in the JointState messages with positions \(names there: none\)"),
        (_tiny_bag([(T0, NAMES[:3], np.zeros(3), np.array([])), (T0, NAMES[3:], np.zeros(3), np.array([]))]), "no JointState message carries all of q1, q2"),
        (_tiny_bag([(0, NAMES, np.zeros(6), np.array([]))] * 2), "topic /joint_states: every header stamp is zero"),
    ],
)
def test_malformed_joint_topics(tmp_path, bag, message) -> None:
    path = write_bag(tmp_path / "b.bag", bag, ros=1)
    with pytest.raises(InputError, match=message) as info:
        bag_to_recording(path, ROBOT, joint_topic="/joint_states", wrench_topic="/ft_sensor/wrench")
    assert _one_line(info.value)


@pytest.mark.parametrize(("ros", "storage", "suffix"), [(1, StoragePlugin.SQLITE3, ".bag"), (2, StoragePlugin.SQLITE3, ".db3"), (2, StoragePlugin.MCAP, ".mcap")])
def test_damaged_bags_raise_only_input_error(tmp_path, ros, storage, suffix) -> None:
    """Truncated files and flipped bytes: rosbags raises all sorts of exceptions; wrenchcal an InputError."""
    joints = [(T0 + k * JOINT_DT, NAMES, np.zeros(6), np.array([])) for k in range(150)]
    wrenches = [(T0 + k * WRENCH_DT + 1, np.ones(6)) for k in range(300)]
    path = write_bag(tmp_path / ("b.bag" if ros == 1 else "b"), _tiny_bag(joints, wrenches), ros, storage)
    source = path if ros == 1 else next(path.glob("*" + suffix))
    data = source.read_bytes()
    rng = np.random.default_rng(0)
    errors = 0
    for trial in range(12):
        damaged = bytearray(data[: rng.integers(len(data))] if trial % 3 == 0 else data)
        for i in rng.integers(0, len(damaged), 0 if trial % 3 == 0 else 20):
            damaged[i] = rng.integers(256)
        target = tmp_path / f"d{trial}{suffix}"
        target.write_bytes(bytes(damaged))
        try:
            bag_to_recording(target, ROBOT, joint_topic="/joint_states", wrench_topic="/ft_sensor/wrench")
        except InputError as exc:
            errors += 1
            assert _one_line(exc)
    assert errors >= 4


class _NamedMedRUE(MedRUE):
    """A MedRUE whose controller publishes its joints as ROS_NAMES (``JointSpec.message_names``)."""

    joints = replace(MEDRUE_JOINTS, source_names=tuple(ROS_NAMES))


def test_joint_states_are_matched_by_name_in_any_order(tmp_path, trajectory) -> None:
    """Shuffled JointState names plus a gripper (and gripper-only messages) give the recording of a plain bag."""
    shuffled, _ = make_bag(trajectory, np.random.default_rng(6), ROS_NAMES, with_velocity=False)
    plain = Bag(wrenches=shuffled.wrenches)
    for stamp, names, position, velocity in shuffled.joints:
        if set(ROS_NAMES) <= set(names):
            by_name = dict(zip(names, position))
            plain.joints.append((stamp, list(ROS_NAMES), np.array([by_name[n] for n in ROS_NAMES]), velocity))
    assert len(plain.joints) < len(shuffled.joints) and shuffled.joints[0][1][0] != ROS_NAMES[0]
    robot = _NamedMedRUE()
    assert robot.joints.message_names == tuple(ROS_NAMES) and robot.joints.columns == MEDRUE_JOINTS.columns
    topics = dict(joint_topic=shuffled.joint_topic, wrench_topic=shuffled.wrench_topic)
    a = bag_to_recording(write_bag(tmp_path / "shuffled.bag", shuffled, ros=1), robot, **topics)  # default: message_names
    b = bag_to_recording(write_bag(tmp_path / "plain.bag", plain, ros=1), robot, **topics)
    c = bag_to_recording(tmp_path / "shuffled.bag", ROBOT, joint_names=ROS_NAMES, **topics)
    for other in (b, c):
        assert other.config_ids == a.config_ids
        np.testing.assert_array_equal(other.q, a.q)
        np.testing.assert_array_equal(other.sample_config, a.sample_config)
        np.testing.assert_array_equal(other.wrench, a.wrench)
        np.testing.assert_array_equal(other.t, a.t)
    np.testing.assert_allclose(a.q, trajectory.poses, atol=1e-12)
    assert any(f"names {', '.join(ROS_NAMES)};" in line for line in a.comments)
    with pytest.raises(InputError, match=r"joint name\(s\) q1, q2, q3, q4, q5, q6 not in the JointState messages"):
        bag_to_recording(tmp_path / "shuffled.bag", ROBOT, **topics)  # the MedRUE's own message names are q1 … q6

"""Robot files: bad ones are one InputError line naming the file and the key; good ones round-trip.

Every bad file is checked twice: through :func:`wrenchcal.robots.get_robot` (an
:class:`~wrenchcal.io.InputError` whose one-line message names the file and the key)
and through the command line (``forward --robot bad.toml``: exit status 2, one
stderr line, nothing written).
"""

from __future__ import annotations

import csv
import importlib.metadata
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from wrenchcal.cli import main
from wrenchcal.io import InputError
from wrenchcal.robots import get_robot

#: A small URDF: two revolute joints and a continuous one, base -> tool.
MINI_URDF = """<?xml version="1.0"?>
<robot name="mini">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2"/>MIMIC</joint>
  <joint name="J3" type="TYPE3"><parent link="l2"/><child link="tool"/>
    <origin xyz="ORIGIN3"/><axis xyz="1 0 0"/></joint>
</robot>
"""


def mini_urdf(mimic: bool = False, type3: str = "continuous", origin3: str = "0.2 0 0", name3: str = "j3") -> str:
    text = MINI_URDF.replace("MIMIC", '<mimic joint="j1"/>' if mimic else "").replace("TYPE3", type3).replace("ORIGIN3", origin3)
    return text.replace('"J3"', f'"{name3}"')


URDF_TOML = """[robot]
urdf = "arm.urdf"
sensor_link = "tool"
[tool]
mass_kg = 1.0
"""

DH_TOML = """[robot]
convention = "dh"
dh = [[90.0, 0.0, 0.0, 162.5], [0.0, -425.0, 0.0, 0.0], [0.0, -392.2, 0.0, 0.0]]
joint_limits_deg = [[-180, 180], [-180, 180], [-180, 180]]
[sensor]
xyz_mm = [0.0, 0.0, 10.0]
rpy_deg = [0.0, 0.0, 0.0]
[mounting]
gravity = [0.0, 0.0, -1.0]
[tool]
mass_kg = 1.0
cog_mm = [0.0, 0.0, 50.0]
tcp_mm = [0.0, 0.0, 100.0]
[workspace]
min_height_mm = 50.0
[motion]
speed_deg_per_s = 60.0
"""


def dh(old: str, new: str) -> str:
    assert old in DH_TOML, old
    return DH_TOML.replace(old, new, 1)


# id: (robot file text, URDF text or None, what the message must name besides the file)
BAD: dict[str, tuple[str, str | None, tuple[str, ...]]] = {
    "sensor_link missing": (URDF_TOML.replace('sensor_link = "tool"\n', ""), mini_urdf(), ("[robot] sensor_link",)),
    "sensor_link unknown": (URDF_TOML.replace('"tool"', '"flange9"'), mini_urdf(), ("sensor_link", "flange9")),
    "urdf missing file": (URDF_TOML.replace("arm.urdf", "absent.urdf"), None, ("absent.urdf",)),
    "urdf not xml": (URDF_TOML, "this is { not xml", ("arm.urdf", "not well-formed XML")),
    "urdf not a robot": (URDF_TOML, "<sdf><model/></sdf>", ("arm.urdf", "<sdf>")),
    "urdf mimic joint": (URDF_TOML, mini_urdf(mimic=True), ("arm.urdf", "'j2'", "mimic")),
    "urdf floating joint": (URDF_TOML, mini_urdf(type3="floating"), ("arm.urdf", "'j3'", "floating")),
    "urdf planar joint": (URDF_TOML, mini_urdf(type3="planar"), ("arm.urdf", "'j3'", "planar")),
    "urdf nan origin": (URDF_TOML, mini_urdf(origin3="nan 0 0"), ("arm.urdf", "'j3'", "<origin xyz>")),
    "urdf joint name with comma": (URDF_TOML, mini_urdf(name3="j,3"), ("urdf joint name", "j,3")),
    "urdf with dh keys": (URDF_TOML.replace("[tool]", 'convention = "dh"\n[tool]'), mini_urdf(), ("[robot]", "convention")),
    "dh row too short": (dh("[0.0, -425.0, 0.0, 0.0]", "[0.0, -425.0, 0.0]"), None, ("[robot] dh row 2",)),
    "dh row too long": (dh("[0.0, -425.0, 0.0, 0.0]", "[0.0, -425.0, 0.0, 0.0, 1.0]"), None, ("[robot] dh row 2",)),
    "dh empty": (dh("dh = [[90.0, 0.0, 0.0, 162.5], [0.0, -425.0, 0.0, 0.0], [0.0, -392.2, 0.0, 0.0]]", "dh = []"), None, ("[robot] dh",)),
    "dh bad convention": (dh('"dh"', '"denavit"'), None, ("[robot] convention", "denavit")),
    "dh with sensor_link": (dh('convention = "dh"', 'convention = "dh"\nsensor_link = "tool0"'), None, ("[robot] sensor_link",)),
    "gravity zero": (dh("gravity = [0.0, 0.0, -1.0]", "gravity = [0.0, 0.0, 0.0]"), None, ("[mounting] gravity",)),
    "gravity two entries": (dh("gravity = [0.0, 0.0, -1.0]", "gravity = [0.0, -1.0]"), None, ("[mounting] gravity",)),
    "nan in dh": (dh("162.5", "nan"), None, ("[robot] dh row 1",)),
    "inf in dh": (dh("162.5", "inf"), None, ("[robot] dh row 1",)),
    "nan in joint limits": (dh("[[-180, 180],", "[[-180, nan],"), None, ("[robot] joint_limits_deg row 1",)),
    "nan in sensor xyz": (dh("xyz_mm = [0.0, 0.0, 10.0]", "xyz_mm = [0.0, nan, 10.0]"), None, ("[sensor] xyz_mm",)),
    "nan in sensor rpy": (dh("rpy_deg = [0.0, 0.0, 0.0]", "rpy_deg = [nan, 0.0, 0.0]"), None, ("[sensor] rpy_deg",)),
    "nan in gravity": (dh("gravity = [0.0, 0.0, -1.0]", "gravity = [0.0, 0.0, nan]"), None, ("[mounting] gravity",)),
    "nan mass": (dh("mass_kg = 1.0", "mass_kg = nan"), None, ("[tool] mass_kg",)),
    "nan in cog": (dh("cog_mm = [0.0, 0.0, 50.0]", "cog_mm = [nan, 0.0, 50.0]"), None, ("[tool] cog_mm",)),
    "nan in tcp": (dh("tcp_mm = [0.0, 0.0, 100.0]", "tcp_mm = [0.0, 0.0, -nan]"), None, ("[tool] tcp_mm",)),
    "nan min height": (dh("min_height_mm = 50.0", "min_height_mm = nan"), None, ("[workspace] min_height_mm",)),
    "nan speed": (dh("speed_deg_per_s = 60.0", "speed_deg_per_s = nan"), None, ("[motion] speed_deg_per_s",)),
    "nan pool size": (dh("min_height_mm = 50.0", "pool_size = nan"), None, ("[workspace] pool_size",)),
    "nan in flange": (dh('convention = "dh"', 'convention = "dh"\nflange_xyz_mm = [0.0, 0.0, nan]'), None, ("[robot] flange_xyz_mm",)),
    "nan in joint ranges": (dh("min_height_mm = 50.0", "joint_ranges_deg = [[-90, 90], [nan, 90], [-90, 90]]"), None, ("[workspace] joint_ranges_deg row 2",)),
    "unknown section": (DH_TOML + "[gripper]\nwidth_mm = 80\n", None, ("[gripper]", "unknown section")),
    "unknown key": (dh("mass_kg = 1.0", "mass_kg = 1.0\ncolour = \"red\""), None, ("[tool]", "colour")),
    "unknown key in robot": (dh('convention = "dh"', 'convention = "dh"\nsensor_frame = "x"'), None, ("[robot]", "sensor_frame")),
    "section not a table": ('robot = "ur5e"\n', None, ("robot",)),
    "no robot section": ("[tool]\nmass_kg = 1.0\n", None, ("[robot]", "missing")),
    "both urdf and dh": (dh('convention = "dh"', 'convention = "dh"\nurdf = "arm.urdf"'), mini_urdf(), ("[robot]", "either")),
    "neither urdf nor dh": ('[robot]\nname = "x"\n[tool]\nmass_kg = 1.0\n', None, ("[robot]", "either")),
    "joint limits too few rows": (dh("[[-180, 180], [-180, 180], [-180, 180]]", "[[-180, 180], [-180, 180]]"), None, ("[robot] joint_limits_deg", "3 rows")),
    "joint limits too many rows": (dh("[[-180, 180], [-180, 180], [-180, 180]]", "[[-180, 180], [-180, 180], [-180, 180], [-1, 1]]"), None, ("[robot] joint_limits_deg", "3 rows")),
    "joint limits lo = hi": (dh("[-180, 180]]", "[10, 10]]"), None, ("[robot] joint_limits_deg",)),
    "joint limits lo > hi": (dh("[[-180, 180],", "[[180, -180],"), None, ("[robot] joint_limits_deg",)),
    "joint limit row of three": (dh("[[-180, 180],", "[[-180, 0, 180],"), None, ("[robot] joint_limits_deg row 1",)),
    "mass zero": (dh("mass_kg = 1.0", "mass_kg = 0.0"), None, ("[tool] mass_kg",)),
    "mass negative": (dh("mass_kg = 1.0", "mass_kg = -1"), None, ("[tool] mass_kg",)),
    "mass missing": (dh("mass_kg = 1.0\n", ""), None, ("[tool] mass_kg", "missing")),
    "mass a string": (dh("mass_kg = 1.0", 'mass_kg = "1 kg"'), None, ("[tool] mass_kg",)),
    "pool size negative": (dh("min_height_mm = 50.0", "pool_size = -5"), None, ("[workspace] pool_size",)),
    "pool size zero": (dh("min_height_mm = 50.0", "pool_size = 0"), None, ("[workspace] pool_size",)),
    "target size negative": (dh("min_height_mm = 50.0", "target_size = -1"), None, ("[workspace] target_size",)),
    "pool size float": (dh("min_height_mm = 50.0", "pool_size = 100.5"), None, ("[workspace] pool_size",)),
    "speed zero": (dh("speed_deg_per_s = 60.0", "speed_deg_per_s = 0"), None, ("[motion] speed_deg_per_s",)),
    "joint name with comma": (dh('convention = "dh"', 'convention = "dh"\njoint_names = ["a", "b,c", "d"]'), None, ("[robot] joint_names", "b,c")),
    "joint names wrong count": (dh('convention = "dh"', 'convention = "dh"\njoint_names = ["a", "b"]'), None, ("[robot] joint_names",)),
    "joint names repeated": (dh('convention = "dh"', 'convention = "dh"\njoint_names = ["a", "a", "b"]'), None, ("[robot] joint_names",)),
    "robot name with space": (dh('convention = "dh"', 'convention = "dh"\nname = "my arm"'), None, ("[robot] name",)),
    "joint ranges outside limits": (dh("min_height_mm = 50.0", "joint_ranges_deg = [[-90, 90], [-200, 90], [-90, 90]]"), None, ("[workspace] joint_ranges_deg", "q2_deg")),
    "not toml": ("[robot\nname = ", None, ("not a TOML",)),
    "urdf locked joint": (URDF_TOML, mini_urdf().replace('lower="-2" upper="2"', 'lower="0.5" upper="0.5"'), ("[robot] urdf", "j2", "locked")),
}


def write_bad(tmp_path: Path, case: str) -> Path:
    text, urdf, _ = BAD[case]
    if urdf is not None:
        (tmp_path / "arm.urdf").write_text(urdf)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def test_the_base_files_are_good(tmp_path: Path):
    """The bad files are one edit away from these good ones."""
    (tmp_path / "arm.urdf").write_text(mini_urdf())
    (tmp_path / "urdf.toml").write_text(URDF_TOML)
    (tmp_path / "dh.toml").write_text(DH_TOML)
    assert get_robot(str(tmp_path / "urdf.toml")).joints.columns == ("j1_deg", "j2_deg", "j3_deg")
    assert get_robot(str(tmp_path / "dh.toml")).joints.columns == ("q1_deg", "q2_deg", "q3_deg")


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_robot_file_is_one_line_naming_file_and_key(tmp_path: Path, case: str):
    path = write_bad(tmp_path, case)
    with pytest.raises(InputError) as info:
        get_robot(str(path))
    message = str(info.value)
    assert "\n" not in message and message.strip() == message and message
    assert "bad.toml" in message
    for part in BAD[case][2]:
        assert part in message, f"{case}: {message!r} does not name {part!r}"


def test_unknown_robot_name_and_absent_file():
    with pytest.raises(InputError, match="unknown robot 'ur99'"):
        get_robot("ur99")
    with pytest.raises(InputError, match="no such robot file"):
        get_robot("/nonexistent/arm.toml")


@pytest.mark.parametrize("case", ["sensor_link unknown", "urdf not xml", "urdf mimic joint", "urdf floating joint", "dh row too short", "gravity zero",
                                  "nan in dh", "nan mass", "unknown section", "both urdf and dh", "neither urdf nor dh", "joint limits lo > hi",
                                  "mass negative", "pool size negative", "joint name with comma", "not toml"])
def test_cli_bad_robot_file_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, case: str):
    path = write_bad(tmp_path, case)
    joints = tmp_path / "j.csv"
    joints.write_text("q1_deg,q2_deg,q3_deg\n0,10,20\n")
    out = tmp_path / "o.csv"
    result = CliRunner().invoke(main, ["forward", "--robot", str(path), "--joints", str(joints), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("wrenchcal: ") and "bad.toml" in lines[0]
    assert result.stdout == ""
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["bad.toml", "j.csv"] + (["arm.urdf"] if BAD[case][1] is not None else []))


def _ur5_urdf() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf")))


def read_csv(path: Path) -> dict[str, list[str]]:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    return {name: [row[name] for row in rows] for name in rows[0]}


def test_cli_forward_round_trip_with_a_urdf_robot_file(tmp_path: Path):
    """``forward --robot my_arm.toml``: joints in ``<urdf joint>_deg`` columns, positions as ``robot.forward``."""
    folder = tmp_path / "arm"
    folder.mkdir()
    shutil.copy(_ur5_urdf(), folder / "ur5.urdf")
    robot_file = folder / "my_arm.toml"
    robot_file.write_text(
        '[robot]\nname = "my_arm"\nurdf = "ur5.urdf"\nsensor_link = "tool0"\n'
        "[sensor]\nxyz_mm = [0.0, 0.0, 12.0]\nrpy_deg = [0.0, 0.0, 30.0]\n"
        "[tool]\nmass_kg = 0.9\ncog_mm = [0.0, 5.0, 45.0]\ntcp_mm = [0.0, 0.0, 110.0]\n"
    )
    robot = get_robot(str(robot_file))
    columns = robot.joints.columns
    assert columns == tuple(f"{j}_deg" for j in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"))
    rng = np.random.default_rng(3)
    q_deg = np.round(rng.uniform(-170, 170, size=(25, 6)), 3)
    joints = tmp_path / "j.csv"
    joints.write_text(",".join(reversed(columns)) + "\n" + "".join(",".join(repr(v) for v in row[::-1]) + "\n" for row in q_deg.tolist()))  # any column order
    out = tmp_path / "o.csv"
    result = CliRunner().invoke(main, ["forward", "--robot", str(robot_file), "--joints", str(joints), "--out", str(out)])
    assert result.exit_code == 0, result.output
    table = read_csv(out)
    expected = robot.forward(np.deg2rad(q_deg))
    got = np.column_stack([np.array(table[c], dtype=float) for c in ("x_mm", "y_mm", "z_mm")])
    np.testing.assert_allclose(got, expected.position * 1e3, rtol=1e-15, atol=1e-12)
    for k, c in enumerate(columns):
        np.testing.assert_array_equal(np.array(table[c], dtype=float), q_deg[:, k])
    wrench = np.column_stack([np.array(table[c], dtype=float) for c in ("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm")])
    np.testing.assert_allclose(wrench, expected.wrench, rtol=0, atol=1e-13)
    quat = np.column_stack([np.array(table[c], dtype=float) for c in ("qw", "qx", "qy", "qz")])
    assert expected.rotation is not None
    reference = Rotation.from_matrix(expected.rotation).as_quat()[:, [3, 0, 1, 2]]  # scalar last -> first
    reference *= np.where(reference[:, :1] < 0, -1.0, 1.0)
    np.testing.assert_allclose(quat, reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(wrench[:, :3], axis=1), 0.9 * 9.81, rtol=1e-13)
    assert table["valid"] == ["true"] * len(q_deg)
    assert not math.isnan(float(table["x_mm"][0]))


@pytest.mark.parametrize(
    ("kind", "limits_deg", "expected_deg"),
    [
        ("angle", (-360.0, 360.0), (-180.0, 180.0)),  # a full turn or more: one turn, [-180, 180] where it fits
        ("angle", (0.0, 400.0), (0.0, 360.0)),  # ... else the turn inside the limits closest to -180
        ("angle", (-400.0, -20.0), (-380.0, -20.0)),
        ("angle", (47.0, 313.0), (47.0, 313.0)),  # less than a turn: the limits, beyond ±180 too
        ("angle", (190.0, 300.0), (190.0, 300.0)),
        ("angle", (-170.0, 170.0), (-170.0, 170.0)),
        ("length", (-1000.0, 1000.0), (-1000.0, 1000.0)),  # a prismatic joint: its limits
    ],
)
def test_default_joint_ranges_keep_every_orientation_the_limits_allow(kind: str, limits_deg, expected_deg) -> None:
    from wrenchcal.robots.robotfile import default_joint_range

    unit = math.pi / 180.0 if kind == "angle" else 1e-3
    low, high = default_joint_range(kind, limits_deg[0] * unit, limits_deg[1] * unit)
    np.testing.assert_allclose((low / unit, high / unit), expected_deg, atol=1e-9)
    assert limits_deg[0] * unit - 1e-12 <= low < high <= limits_deg[1] * unit + 1e-12


def test_a_joint_range_beyond_180_degrees_is_sampled_as_the_limits_give_it(tmp_path: Path) -> None:
    text = dh("[[-180, 180], [-180, 180], [-180, 180]]", "[[-180, 180], [47, 313], [190, 300]]")
    (tmp_path / "wide.toml").write_text(text)
    robot = get_robot(str(tmp_path / "wide.toml"))
    np.testing.assert_allclose(np.degrees(robot.workspace.lower), [-180.0, 47.0, 190.0])
    np.testing.assert_allclose(np.degrees(robot.workspace.upper), [180.0, 313.0, 300.0])
    q = np.degrees(robot.workspace.sample(robot, 4000, np.random.default_rng(0), "whole").q)
    assert q[:, 1].max() > 250.0 and q[:, 2].min() >= 190.0


ONE_VERTICAL_JOINT_URDF = """<?xml version="1.0"?>
<robot name="turntable">
  <link name="base"/><link name="l1"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"/></joint>
</robot>
"""


def test_a_robot_that_never_tilts_the_sensor_cannot_be_calibrated(tmp_path: Path) -> None:
    (tmp_path / "arm.urdf").write_text(ONE_VERTICAL_JOINT_URDF)
    (tmp_path / "arm.toml").write_text(URDF_TOML.replace('sensor_link = "tool"', 'sensor_link = "l1"'))
    result = CliRunner().invoke(main, ["plan", "--robot", str(tmp_path / "arm.toml"), "--n", "10", "--pool-size", "200", "--out", str(tmp_path / "plan.csv")])
    assert result.exit_code == 3, result.output
    line = result.output.strip().splitlines()[-1]
    assert line.startswith("wrenchcal: calibration failed: ") and "do not turn the sensor against gravity" in line and "Fz_N" in line
    assert not (tmp_path / "plan.csv").exists()
